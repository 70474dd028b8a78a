"""Run metrics of summary.json (docs/interface.md s. 3), accumulated sample by sample.

A *sample* is the state at the start of every integration step and the final state. Each
robot's nearest squared distance comes from the backend (``near2``: exact below the cell radius
r = max(s_d, 2 robot_radius), inf above), so the smallest distance is exact; when no robot has
a neighbour closer than r it is found with a k-d tree. Collisions (pairs closer than
2 robot_radius <= r) come from the compiled backend's neighbour scan (it lists them with
near2), or, for the CasADi backend, from a k-d tree among the robots with near2 below
(2 robot_radius)^2, only at samples whose smallest distance is below 2 robot_radius.
"""

from __future__ import annotations

import array
import math

import numpy as np
from scipy.spatial import cKDTree

from . import obstacles as obst
from .neighbours import pairs_within

__all__ = ["Metrics", "SUMMARY_KEYS", "SCHEMA"]

SCHEMA = "cno-analysis/simulate/1"
SUMMARY_KEYS = ("schema", "n_robots", "duration", "steps", "min_distance", "min_distance_time",
                "min_distance_pair", "final_min_spacing",
                "final_mean_nearest_spacing", "max_tracking_error_final", "collisions",
                "obstacle_intrusions", "wall_time_s", "step_stability", "setup_time_s",
                "stepping_time_s", "output_time_s")


def exact_nearest(P: np.ndarray, near2: np.ndarray | None = None,
                  radius2: float = 0.0) -> np.ndarray:
    """Distance from each robot to its nearest other robot (inf for a single robot); (N,).

    ``near2`` (optional): each robot's smallest squared distance to another, exact where it is
    below ``radius2`` (the backends' ``near2``): those robots take its square root, and only the
    others are looked up in a k-d tree."""
    n = P.shape[0]
    if n < 2:
        return np.full(n, np.inf)
    if near2 is None:
        dist, _ = cKDTree(P[:, :2]).query(P[:, :2], k=2)
        return dist[:, 1]
    out = np.sqrt(near2)
    far = np.flatnonzero(~(near2 < radius2))
    if far.size * n <= 200_000:   # a few robots: directly, cheaper than building a tree
        for i in far:
            d = P[:, :2] - P[i, :2]
            r2 = np.einsum("ij,ij->i", d, d)
            r2[i] = np.inf
            out[i] = math.sqrt(float(np.min(r2)))
    else:
        dist, _ = cKDTree(P[:, :2]).query(P[far, :2], k=2)
        out[far] = dist[:, 1]
    return out


def unique_sorted(keys: np.ndarray) -> np.ndarray:
    """The distinct values of ``keys`` in increasing order, as ``np.unique``; by sorting, which
    for these nearly sorted key arrays is ~100x faster than NumPy 2's hash-based ``np.unique``
    (3e5 int64 keys: 1 ms against 0.16 s)."""
    out = np.sort(keys)
    if out.size < 2:
        return out
    new = np.empty(out.size, dtype=bool)
    new[0] = True
    np.not_equal(out[1:], out[:-1], out=new[1:])
    return out[new]


def _pair_of(q: np.ndarray, i: int) -> tuple[int, int]:
    """The pair (i < j) of robot ``i`` and its nearest other robot (one O(N) scan)."""
    d2 = ((q[:, :2] - q[i, :2]) ** 2).sum(axis=1)
    d2[i] = math.inf
    j = int(np.argmin(d2))
    return (i, j) if i < j else (j, i)


class Metrics:
    """Accumulates min distance, collisions, intrusions and the final-window tracking error."""

    def __init__(self, n: int, robot_radius: float, obstacles, radius: float):
        self.n = n
        self.collide = 2.0 * robot_radius
        # x * x, not x ** 2: a radius past 1e154 squares to inf instead of raising
        self.collide2 = self.collide * self.collide
        self.radius2 = radius * radius
        self.obstacles = tuple(obstacles)
        self.min_r2 = math.inf
        self.min_time = None          # the sample time and the pair (i < j) of min_r2
        self.min_pair = None
        # colliding pairs as keys i n + j (i < j): arrays per sample, merged now and then
        self._pairs = np.zeros(0, dtype=np.int64)
        self._pending: list[np.ndarray] = []
        self.intrusions = 0
        # per sample: its time and largest rho (the final window is the last 10 % of the run
        # as kept, known only at the end: a run that diverged ends early); 8 bytes each
        self._sample_t = array.array("d")
        self._sample_rho = array.array("d")

    def observe(self, t: float, q: np.ndarray, rho: np.ndarray, near2: np.ndarray,
                colliding: np.ndarray | None = None) -> float:
        """Fold in one sample; returns its smallest pair distance (inf for N = 1).

        ``colliding``: the keys i n + j (i < j) of the sample's pairs closer than
        2 robot_radius when the backend listed them in its neighbour scan (the compiled one);
        None: they are searched here."""
        smallest = math.inf
        if self.n >= 2:
            closest = int(np.argmin(near2))
            smallest2 = float(near2[closest])
            if not smallest2 < self.radius2:
                nearest = exact_nearest(q)
                closest = int(np.argmin(nearest))
                smallest2 = float(nearest[closest]) ** 2
            smallest = math.sqrt(smallest2)
            if smallest2 < self.min_r2:
                self.min_r2 = smallest2
                self.min_time = float(t)
                self.min_pair = _pair_of(q, closest)
            if colliding is not None:
                if colliding.size:
                    self._pending.append(colliding)
            elif smallest2 < self.collide2:  # else no pair is closer (skip the search)
                # both robots of a colliding pair have near2 < collide^2 (exact there, since
                # collide <= the cell radius): search among those robots only
                close = np.flatnonzero(near2 < self.collide2)
                i, j = pairs_within(q[close], self.collide)
                self._pending.append(close[i] * self.n + close[j])
            if len(self._pending) >= 64:
                self._merge()
        if self.obstacles:
            self.intrusions += int(np.count_nonzero(obst.inside(q[:, :2], self.obstacles)))
        self._sample_t.append(float(t))
        self._sample_rho.append(float(np.max(rho)) if rho.size else 0.0)
        return smallest

    def _max_rho_final(self, duration: float) -> float | None:
        """Largest rho over the samples in the last 10 % of the run (t >= 0.9 ``duration``,
        the time the run reached); None when a rho there is not finite."""
        start = 0.9 * duration
        t = np.frombuffer(self._sample_t, dtype=float)
        rho = np.frombuffer(self._sample_rho, dtype=float)
        tail = rho[t >= start - 1e-12 * np.maximum(1.0, np.abs(t))]
        worst = float(np.max(tail)) if tail.size else 0.0
        return worst if math.isfinite(worst) else None   # NaN commands: undefined, null

    def _count_colliding(self) -> int:
        self._merge()
        return int(self._pairs.size)

    def _merge(self) -> None:
        self._pairs = unique_sorted(np.concatenate([self._pairs, *self._pending]))
        self._pending = []

    @property
    def colliding(self) -> set[tuple[int, int]]:
        """Every pair (i, j), i < j, that came closer than 2 robot_radius at a sample."""
        self._merge()
        return {(int(k // self.n), int(k % self.n)) for k in self._pairs}

    def summary(self, n: int, duration: float, steps: int, q_final: np.ndarray,
                near2_final: np.ndarray | None = None) -> dict:
        """The summary.json mapping of the run's metrics: :data:`SUMMARY_KEYS` but the timings
        (the loop adds them) and ``step_stability`` (None: the step-size diagnostic,
        :mod:`cno_analysis.scenario.step_stability`, is run by the commands that report it).
        ``near2_final``: the backend's near2 at ``q_final`` (same order), if known."""
        nearest = exact_nearest(q_final, near2_final, self.radius2)
        finite = nearest[np.isfinite(nearest)]
        return {
            "schema": SCHEMA,
            "n_robots": int(n),
            "duration": float(duration),
            "steps": int(steps),
            "min_distance": math.sqrt(self.min_r2) if math.isfinite(self.min_r2) else None,
            "min_distance_time": self.min_time,
            "min_distance_pair": list(self.min_pair) if self.min_pair is not None else None,
            "final_min_spacing": float(np.min(finite)) if finite.size else None,
            "final_mean_nearest_spacing": float(np.mean(finite)) if finite.size else None,
            "max_tracking_error_final": self._max_rho_final(duration),
            "collisions": self._count_colliding(),
            "obstacle_intrusions": int(self.intrusions),
            "wall_time_s": None,   # the timings are filled in by the loop
            "step_stability": None,
            "setup_time_s": None,
            "stepping_time_s": None,
            "output_time_s": None,
        }
