"""The paper's scenarios as run by the reference simulator, for the gate to judge.

- :mod:`.run` - the file's own scenario run (judged in :mod:`cno_analysis.check.scenario_section`);
- :mod:`.step_stability` - the RK4 step limits of a run (``summary.json`` ``step_stability``).

This layer sits above the simulator and the formation analyses it combines.
"""
