"""The sections of a parameter file as frozen dataclasses, and the bounds every section obeys.

The defaults are the paper's flocking set (Fig. 5) with our choices for what the paper leaves
open (README, "Parameters the paper does not give"); the rules are in :mod:`.rules` and
:mod:`.build`, the whole set in :mod:`.paramset`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

INF = math.inf

#: Largest swarm accepted (the simulator is built and benchmarked to 1e5 robots; 1e6 take about
#: 5 GiB); beyond it arrays of the state alone exhaust this machine.
MAX_ROBOTS = 1_000_000
#: |x|, |y| of given positions: the simulator treats states beyond this as diverged
#: (``simulate.tolerances.DIVERGENCE_BOUND`` is this number).
COORDINATE_BOUND = 1e6
#: Longest run accepted, in steps of ``scenario.dt`` (1e8 steps of 20 robots take hours here).
MAX_STEPS = 10**8


@dataclass(frozen=True)
class PotentialParams:
    """Gaussian attraction/repulsion of (eq. 6-7), repulsive sign as in (eq. 7).

    u(r) = c_r exp(-r^2/l_r) - c_a exp(-r^2/l_a); robots interact only within ``sensing_distance``.
    """

    c_a: float = 1.0
    l_a: float = 1.0
    c_r: float = 1.0
    l_r: float = 0.1
    sensing_distance: float = 2.0


@dataclass(frozen=True)
class TrackingParams:
    """Tracking law of (eq. 4): v = gamma rho cos(dphi), w = k dphi + dphi_d/dt."""

    k: float = 5.0
    gamma: float = 5.0
    feedforward: str = "exact"
    v_max: float = INF
    w_max: float = INF
    sample_period: float = 0.0


@dataclass(frozen=True)
class FormationParams:
    """Desired point of (eq. 10): P_d = P_r + alpha1 F_i + s_oi alpha2 P_oi."""

    alpha1: float = 0.5
    alpha2: float = 0.5
    n_robots: int = 20
    robot_radius: float = 0.05


@dataclass(frozen=True)
class ReferenceParams:
    """The reference P_r(t) of (eq. 10) and the speed bound used by the tracking bounds (eq. 5)."""

    max_speed: float = 1.0
    type: str = "static"
    position: tuple[float, float] = (0.0, 0.0)
    velocity: tuple[float, float] = (1.0, 0.0)
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 1.0
    omega: float = 0.5
    points: tuple[tuple[float, float], ...] = ((0.0, 0.0), (1.0, 0.0))
    speed: float = 1.0


@dataclass(frozen=True)
class ScenarioParams:
    """Simulation set-up (docs/interface.md s. 1, scenario sections)."""

    duration: float = 10.0
    dt: float = 0.01
    seed: int = 0
    initial_state: tuple[tuple[float, float, float], ...] | None = None
    initial_region: tuple[float, float, float, float] = (-2.0, 2.0, -2.0, 2.0)
    #: the random start redraws a robot closer than 2 robot_radius to another (physical robots
    #: cannot start overlapped); false: the literal independent uniform draw
    redraw_overlaps: bool = True


@dataclass(frozen=True)
class LeaderParams:
    """Leader following: robot 0 tracks P_r and ignores the formation (Sec. 4.1)."""

    enabled: bool = False


@dataclass(frozen=True)
class Obstacle:
    """A circle (``center``, ``radius``) or an axis-aligned rectangle (``min``, ``max``)."""

    type: str = "circle"
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.5
    min: tuple[float, float] = (0.0, 0.0)
    max: tuple[float, float] = (1.0, 1.0)


@dataclass(frozen=True)
class ObstacleAvoidanceParams:
    """Obstacle term of (eq. 8, 9, 11)."""

    detection_distance: float = 0.3
    angle_range: tuple[float, float] = (2.0, 2.0 * math.pi)
    mode: str = "direction"


#: Most simulated starts one ``check`` may spend on the collision probability.
MAX_SAFETY_RUNS = 100_000


@dataclass(frozen=True)
class SafetyParams:
    """The collision-probability check over the start distribution (docs/interface.md s. 1).

    ``runs`` seeded starts at most (seeds ``scenario.seed``, ``seed + 1``, ...), looked at after
    ``first_look`` runs and at every doubling; the check passes when the one-sided exact
    (Clopper-Pearson) upper bound on the collision probability, at ``confidence`` shared over
    the looks, is at most ``max_collision_probability`` (``proofs/safety.md``).
    """

    runs: int = 64
    first_look: int = 8
    confidence: float = 0.95
    max_collision_probability: float = 0.1


SECTIONS: dict[str, type] = {
    "potential": PotentialParams,
    "tracking": TrackingParams,
    "formation": FormationParams,
    "reference": ReferenceParams,
    "scenario": ScenarioParams,
    "leader": LeaderParams,
    "obstacle_avoidance": ObstacleAvoidanceParams,
    "safety": SafetyParams,
}
ARRAY_SECTIONS: dict[str, type] = {"obstacles": Obstacle}


def to_dict_section(obj: Any) -> Any:
    """Plain (JSON/TOML-friendly) form of a section dataclass, tuples as lists."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict_section(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict_section(x) for x in obj]
    return obj
