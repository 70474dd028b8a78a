"""Safety over the start distribution: collision probability with exact confidence bounds.

- :mod:`.stats`: one-sided Clopper-Pearson bounds and the group-sequential rule;
- :mod:`.collisions`: seeded starts simulated until the rule decides.

The verdict is the gate's (:mod:`cno_analysis.check.scenario_section`); the statistics are
derived in ``proofs/safety.md``.
"""

from .collisions import CollisionStudy, RunOutcome, collision_study, fixed_start, run_start
from .stats import clopper_pearson_lower, clopper_pearson_upper, planned_looks, sequential_decision

__all__ = ["CollisionStudy", "RunOutcome", "collision_study", "fixed_start", "run_start",
           "clopper_pearson_lower", "clopper_pearson_upper", "planned_looks",
           "sequential_decision"]
