"""The ``scenario`` section of ``check``: the file's own scenario, simulated (eq. 3, 4, 7-11).

The equilibrium analyses say where the swarm ends, not what happens on the way: the Fig. 5
flocking run has 9 pairs closer than 2 robot_radius during its transient although its
equilibrium is safe. So ``check`` also runs the scenario the file describes (initial region or
state, reference, obstacles) through the reference simulator and judges the run:

- ``scenario.collisions``: ``fail`` if any pair came closer than 2 robot_radius, or a robot
  entered an obstacle; ``pass`` if none did in a run that completed with ``scenario.dt`` inside
  the RK4 stability limits of its final configuration; ``inconclusive`` if the run diverged, its
  step was beyond those limits, or it is larger than :data:`MAX_ROBOT_STEPS` (run
  ``cno-analysis simulate`` for it).

One run from one seeded start is evidence about that start, not about every start.
"""

from __future__ import annotations

from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

__all__ = ["MAX_ROBOT_STEPS", "check_section"]

#: Largest run ``check`` simulates (robots x steps; about 2 s on this machine).
MAX_ROBOT_STEPS = 1_000_000


def check_section(params) -> CheckSection:
    """Simulate ``params``' scenario and judge collisions and obstacle intrusions."""
    n = params.formation.n_robots
    steps = max(1, round(params.scenario.duration / params.scenario.dt))
    if n * steps > MAX_ROBOT_STEPS:
        data = {"simulated": False, "collisions": None, "obstacle_intrusions": None,
                "robot_steps": n * steps}
        return CheckSection("scenario", data, [Check(
            "scenario.collisions", INCONCLUSIVE,
            f"{n} robots x {steps} steps = {n * steps:.3g} robot-steps is more than check "
            f"simulates ({MAX_ROBOT_STEPS:.0e}); run `cno-analysis simulate` on this file")])
    from . import step_stability
    from ..simulate import simulate

    r = simulate(params)
    step_stability.attach(r)
    s = r.summary
    data = {"simulated": True, "status": r.status, "message": r.message,
            "collisions": s["collisions"], "obstacle_intrusions": s["obstacle_intrusions"],
            "min_distance": s["min_distance"], "final_min_spacing": s["final_min_spacing"],
            "max_tracking_error_final": s["max_tracking_error_final"],
            "step_stability": s["step_stability"], "warnings": list(r.warnings),
            "robot_steps": n * steps}
    need = 2.0 * params.formation.robot_radius
    closest = "n/a" if s["min_distance"] is None else f"{s['min_distance']:.4g}"
    what = (f"{n} robots, {s['duration']:g} s from seed {params.scenario.seed}: smallest pair "
            f"distance {closest} (2 robot_radius = {need:g}), {s['collisions']} colliding "
            f"pair(s), {s['obstacle_intrusions']} obstacle intrusion sample(s)")
    if s["collisions"] or s["obstacle_intrusions"]:
        status = FAIL
        why = f"{what}; the transient is unsafe even where the equilibrium is safe"
    elif r.status != "ok":
        status, why = INCONCLUSIVE, f"the run did not complete: {r.message}"
    elif s["step_stability"] is not None and not s["step_stability"]["within_limits"]:
        status, why = INCONCLUSIVE, f"{what}; but {r.warnings[0]}"
    else:
        status, why = PASS, f"{what}; one seeded start, not every start"
    return CheckSection("scenario", data, [Check("scenario.collisions", status, why)])
