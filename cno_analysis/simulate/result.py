"""What a run returns: :class:`SimulationResult`, its status words and the summary's timing
keys (docs/interface.md s. 3)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SimulationResult", "OK", "DIVERGED", "timings", "add_output_time"]

OK = "ok"
DIVERGED = "diverged"


@dataclass
class SimulationResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Times of the recorded frames (every ``record_every``-th step, and the last state).
    state : ndarray, shape (T, N, 3)
        x, y, phi of each robot (phi is not wrapped).
    desired : ndarray, shape (T, N, 2)
        P_d of (eq. 10) at each frame.
    reference : ndarray, shape (T, 2)
        The reference P_r(t) (the leader's target in leader mode).
    summary : dict
        Exactly the keys of summary.json (docs/interface.md s. 3).
    status : str
        ``"ok"`` or ``"diverged"``.
    message : str
        What happened; for a diverged run, the step, time and robot.
    sample_t, min_distance_t : ndarray, shape (S,)
        Every sample (step start and final state) and its smallest pair distance.
    mean_nearest_t : ndarray, shape (T,)
        Mean nearest-neighbour distance at each frame (over robots with a neighbour within the
        interaction radius).
    failed_step, failed_robot : int
        Where a diverged run stopped (-1 otherwise).
    warnings : list of str
        A duration that is not a whole number of steps; :func:`cno_analysis.scenario.step_stability.attach`
        adds ``scenario.dt`` beyond RK4's stability limits at the final configuration. The CLI
        prints them on stderr.
    neighbour_builds : int
        Neighbour-search builds (one per evaluation of the right-hand side).
    final_reference : ndarray, shape (4,)
        P_r and dP_r/dt at the last sample (for the step-size diagnostic).
    """

    t: np.ndarray
    state: np.ndarray
    desired: np.ndarray
    reference: np.ndarray
    summary: dict
    status: str
    message: str
    params: object = None
    sample_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    min_distance_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mean_nearest_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    failed_step: int = -1
    failed_robot: int = -1
    backend: str = "compiled"
    integrator: str = "rk4"
    neighbour_builds: int = 0
    encounters: int = 0
    warnings: list = field(default_factory=list)
    final_reference: np.ndarray = field(default_factory=lambda: np.zeros(4))

    @property
    def success(self) -> bool:
        return self.status == OK


def timings(setup: float, stepping: float, output: float) -> dict:
    """The summary.json timing keys: ``wall_time_s`` is the sum of the three parts."""
    return {"wall_time_s": float(setup + stepping + output), "setup_time_s": float(setup),
            "stepping_time_s": float(stepping), "output_time_s": float(output)}


def add_output_time(summary: dict, seconds: float) -> None:
    """Charge ``seconds`` of work after the run (writing files, diagnostics) to
    ``output_time_s`` and to the total ``wall_time_s``."""
    summary["output_time_s"] = float(summary.get("output_time_s", 0.0) + seconds)
    summary["wall_time_s"] = float(summary.get("wall_time_s", 0.0) + seconds)
