"""The paper's scenarios as run by the reference simulator, judged as the gate needs them.

- :mod:`.run` - the file's own scenario run (the ``scenario`` section of ``check``);
- :mod:`.step_stability` - the RK4 step limits of a run (``summary.json`` ``step_stability``).

This layer sits above the simulator and the formation analyses it combines.
"""
