"""Obstacle geometry and the encounter switch of (eq. 9, 11).

Distances are to the obstacle's boundary (0 inside). A robot *meets* an obstacle (s_oi = 1 of
eq. 11) while its distance to some obstacle is at most ``detection_distance``. Each new
encounter (s_oi switching 0 -> 1) draws a fresh angle theta_oi uniformly from ``angle_range``
(eq. 9, printed as random[2, 2 pi]) from the run's seeded generator; the angle is kept for the
whole encounter. The switch and the angle are updated at the start of each integration step and
held during it, so the right-hand side is smooth within a step. The offset P_oi itself (eq. 8)
is a kernel (:func:`cno_analysis.simulate.kernels.obstacle_offset`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["distance", "EncounterState"]


def distance(P: np.ndarray, obstacles) -> np.ndarray:
    """Distance from each position to the nearest obstacle (0 inside, inf with no obstacles).

    Parameters
    ----------
    P : ndarray, shape (N, 2)
    obstacles : sequence of :class:`~cno_analysis.params.Obstacle`

    Returns
    -------
    ndarray, shape (N,)
    """
    out = np.full(P.shape[0], np.inf)
    for ob in obstacles:
        if ob.type == "circle":
            c = np.asarray(ob.center)
            dist = np.maximum(np.hypot(P[:, 0] - c[0], P[:, 1] - c[1]) - ob.radius, 0.0)
        else:
            lo, hi = np.asarray(ob.min), np.asarray(ob.max)
            gap = np.maximum(np.maximum(lo - P, P - hi), 0.0)
            dist = np.hypot(gap[:, 0], gap[:, 1])
        out = np.minimum(out, dist)
    return out


def inside(P: np.ndarray, obstacles) -> np.ndarray:
    """True where a position lies strictly inside some obstacle; shape (N,)."""
    out = np.zeros(P.shape[0], dtype=bool)
    for ob in obstacles:
        if ob.type == "circle":
            c = np.asarray(ob.center)
            out |= np.hypot(P[:, 0] - c[0], P[:, 1] - c[1]) < ob.radius
        else:
            lo, hi = np.asarray(ob.min), np.asarray(ob.max)
            out |= np.all((P > lo) & (P < hi), axis=1)
    return out


class EncounterState:
    """Per-robot s_oi (eq. 11) and theta_oi (eq. 9), updated at the start of each step."""

    def __init__(self, n: int, obstacles, avoidance, rng: np.random.Generator):
        self.obstacles = tuple(obstacles)
        self.detection = float(avoidance.detection_distance)
        self.low, self.high = (float(a) for a in avoidance.angle_range)
        self.rng = rng
        self.s_o = np.zeros(n)
        self.theta = np.zeros(n)
        self.rot = np.column_stack([np.ones(n), np.zeros(n)])
        self.encounters = 0

    def update(self, P: np.ndarray) -> None:
        """Switch s_oi on/off from the positions ``P`` (N, 2); draw theta for new encounters."""
        if not self.obstacles:
            return
        meet = distance(P, self.obstacles) <= self.detection
        new = meet & (self.s_o == 0.0)
        count = int(np.count_nonzero(new))
        if count:
            self.theta[new] = self.rng.uniform(self.low, self.high, size=count)
            self.encounters += count
        self.theta[~meet] = 0.0  # eq. 9: theta = 0 otherwise
        self.s_o = meet.astype(float)
        self.rot = np.ascontiguousarray(np.column_stack([np.cos(self.theta), np.sin(self.theta)]))
