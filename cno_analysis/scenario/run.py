"""The file's own scenario, simulated (eq. 3, 4, 7-11): what the ``scenario`` section judges.

The equilibrium analyses say where the swarm ends, not what happens on the way: the Fig. 5
flocking run has 9 pairs closer than 2 robot_radius during its transient although its
equilibrium is safe. So ``check`` also runs the scenario the file describes (initial region or
state, reference, obstacles) through the reference simulator, with the RK4 step limits of its
final configuration attached (:mod:`.step_stability`); the verdict is
:mod:`cno_analysis.check.scenario_section`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ScenarioRun", "scenario_steps", "run_scenario"]


@dataclass(frozen=True)
class ScenarioRun:
    """One seeded run of the file's scenario, as the ``scenario`` section reports it.

    ``status`` and ``message`` are the simulator's; the other fields are its ``summary.json``
    values of the same names (``step_stability`` from :func:`.step_stability.attach`), and
    ``warnings`` its warnings, the step limits' first.
    """

    status: str
    message: str
    duration: float
    collisions: int
    obstacle_intrusions: int
    min_distance: float | None
    min_distance_time: float | None
    min_distance_pair: tuple[int, int] | None
    final_min_spacing: float | None
    max_tracking_error_final: float | None
    step_stability: dict | None
    warnings: tuple[str, ...]


def scenario_steps(params) -> int:
    """The number of RK4 steps of ``params``' scenario (at least one)."""
    return max(1, round(params.scenario.duration / params.scenario.dt))


def run_scenario(params) -> ScenarioRun:
    """Simulate ``params``' scenario and attach the RK4 step limits of its final configuration."""
    from . import step_stability
    from ..simulate import simulate

    r = simulate(params)
    step_stability.attach(r)
    s = r.summary
    return ScenarioRun(
        status=r.status, message=r.message, duration=s["duration"], collisions=s["collisions"],
        obstacle_intrusions=s["obstacle_intrusions"], min_distance=s["min_distance"],
        min_distance_time=s["min_distance_time"],
        min_distance_pair=None if s["min_distance_pair"] is None else tuple(s["min_distance_pair"]),
        final_min_spacing=s["final_min_spacing"],
        max_tracking_error_final=s["max_tracking_error_final"],
        step_stability=s["step_stability"], warnings=tuple(r.warnings))
