"""Run metrics of summary.json (CONTRACT.md s. 3), accumulated sample by sample.

A *sample* is the state at the start of every integration step and the final state. Pair
distances come from the neighbour list, which holds every pair closer than its interaction
radius (>= 2 robot_radius), so the smallest distance and the collisions are exact; when no
listed pair is closer than that radius, the smallest distance is found with a k-d tree.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from . import obstacles as obst

__all__ = ["Metrics", "SUMMARY_KEYS", "SCHEMA"]

SCHEMA = "cno-analysis/simulate/1"
SUMMARY_KEYS = ("schema", "n_robots", "duration", "steps", "min_distance", "final_min_spacing",
                "final_mean_nearest_spacing", "max_tracking_error_final", "collisions",
                "obstacle_intrusions", "wall_time_s", "step_stability")


def exact_nearest(P: np.ndarray) -> np.ndarray:
    """Distance from each robot to its nearest other robot (inf for a single robot); (N,)."""
    if P.shape[0] < 2:
        return np.full(P.shape[0], np.inf)
    dist, _ = cKDTree(P[:, :2]).query(P[:, :2], k=2)
    return dist[:, 1]


class Metrics:
    """Accumulates min distance, collisions, intrusions and the final-window tracking error."""

    def __init__(self, n: int, robot_radius: float, obstacles, final_window_start: float):
        self.n = n
        self.collide2 = (2.0 * robot_radius) ** 2
        self.obstacles = tuple(obstacles)
        self.window_start = final_window_start
        self.min_r2 = math.inf
        self.colliding: set[tuple[int, int]] = set()
        self.intrusions = 0
        self.max_rho_final = 0.0

    def observe(self, t: float, q: np.ndarray, rho: np.ndarray, r2: np.ndarray, nl) -> float:
        """Fold in one sample; returns its smallest pair distance (inf for N = 1)."""
        smallest = math.inf
        if self.n >= 2:
            smallest2 = float(np.min(r2)) if r2.size else math.inf
            if not smallest2 < nl.covered() ** 2:
                smallest2 = float(np.min(exact_nearest(q))) ** 2
            smallest = math.sqrt(smallest2)
            self.min_r2 = min(self.min_r2, smallest2)
            if smallest2 < self.collide2:  # else no listed pair is closer (skip the scan)
                hit = np.flatnonzero(r2 < self.collide2)
                for p in hit:
                    self.colliding.add((int(nl.pi[p]), int(nl.pj[p])))
        if self.obstacles:
            self.intrusions += int(np.count_nonzero(obst.inside(q[:, :2], self.obstacles)))
        if t >= self.window_start - 1e-12 * max(1.0, abs(t)):
            self.max_rho_final = max(self.max_rho_final, float(np.max(rho)))
        return smallest

    def summary(self, n: int, duration: float, steps: int, q_final: np.ndarray,
                wall_time: float, step_stability: dict | None = None) -> dict:
        """The summary.json mapping, exactly :data:`SUMMARY_KEYS` (``step_stability``, a
        contract extension, from :mod:`cno_analysis.simulate.step_stability`)."""
        nearest = exact_nearest(q_final)
        finite = nearest[np.isfinite(nearest)]
        return {
            "schema": SCHEMA,
            "n_robots": int(n),
            "duration": float(duration),
            "steps": int(steps),
            "min_distance": math.sqrt(self.min_r2) if math.isfinite(self.min_r2) else None,
            "final_min_spacing": float(np.min(finite)) if finite.size else None,
            "final_mean_nearest_spacing": float(np.mean(finite)) if finite.size else None,
            "max_tracking_error_final": float(self.max_rho_final),
            "collisions": len(self.colliding),
            "obstacle_intrusions": int(self.intrusions),
            "wall_time_s": float(wall_time),
            "step_stability": step_stability,
        }
