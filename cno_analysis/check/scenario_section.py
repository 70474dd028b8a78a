"""The ``scenario`` section of ``check``: the verdict on the file's own simulated run.

- ``scenario.collisions``: ``fail`` if any pair came closer than 2 robot_radius, or a robot
  entered an obstacle; ``pass`` if none did in a run that completed with ``scenario.dt`` inside
  the RK4 stability limits of its final configuration; ``inconclusive`` if the run diverged, its
  step was beyond those limits, or it is larger than :data:`MAX_ROBOT_STEPS` (run
  ``cno-analysis simulate`` for it).

One run from one seeded start is evidence about that start, not about every start.
"""

from __future__ import annotations

from ..scenario.run import ScenarioRun, run_scenario, scenario_steps
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

__all__ = ["MAX_ROBOT_STEPS", "scenario_data", "section"]

#: Largest run ``check`` simulates (robots x steps; about 2 s on this machine).
MAX_ROBOT_STEPS = 1_000_000


def scenario_data(run: ScenarioRun, robot_steps: int) -> dict:
    """The ``scenario`` section's JSON data for a run that was simulated."""
    return {"simulated": True, "status": run.status, "message": run.message,
            "collisions": run.collisions, "obstacle_intrusions": run.obstacle_intrusions,
            "min_distance": run.min_distance, "final_min_spacing": run.final_min_spacing,
            "max_tracking_error_final": run.max_tracking_error_final,
            "step_stability": run.step_stability, "warnings": list(run.warnings),
            "robot_steps": robot_steps}


def _collisions_check(params, run: ScenarioRun) -> Check:
    """``scenario.collisions`` for a run that was simulated."""
    n = params.formation.n_robots
    need = 2.0 * params.formation.robot_radius
    closest = "n/a" if run.min_distance is None else f"{run.min_distance:.4g}"
    what = (f"{n} robots, {run.duration:g} s from seed {params.scenario.seed}: smallest pair "
            f"distance {closest} (2 robot_radius = {need:g}), {run.collisions} colliding "
            f"pair(s), {run.obstacle_intrusions} obstacle intrusion sample(s)")
    if run.collisions or run.obstacle_intrusions:
        status = FAIL
        why = f"{what}; the transient is unsafe even where the equilibrium is safe"
    elif run.status != "ok":
        status, why = INCONCLUSIVE, f"the run did not complete: {run.message}"
    elif run.step_stability is not None and not run.step_stability["within_limits"]:
        status, why = INCONCLUSIVE, f"{what}; but {run.warnings[0]}"
    else:
        status, why = PASS, f"{what}; one seeded start, not every start"
    return Check("scenario.collisions", status, why)


def section(params) -> CheckSection:
    """Simulate ``params``' scenario and judge collisions and obstacle intrusions."""
    n = params.formation.n_robots
    steps = scenario_steps(params)
    if n * steps > MAX_ROBOT_STEPS:
        data = {"simulated": False, "collisions": None, "obstacle_intrusions": None,
                "robot_steps": n * steps}
        return CheckSection("scenario", data, [Check(
            "scenario.collisions", INCONCLUSIVE,
            f"{n} robots x {steps} steps = {n * steps:.3g} robot-steps is more than check "
            f"simulates ({MAX_ROBOT_STEPS:.0e}); run `cno-analysis simulate` on this file")])
    run = run_scenario(params)
    return CheckSection("scenario", scenario_data(run, n * steps),
                        [_collisions_check(params, run)])
