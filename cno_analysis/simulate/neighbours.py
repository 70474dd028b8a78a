"""Neighbour pair lists for the sensing cut-off of (eq. 6-7): a k-d tree with a Verlet skin.

The list holds every unordered pair closer than ``radius + skin`` at the positions where it was
built. While no robot has moved more than ``skin / 2`` from those positions, every pair closer
than ``radius`` is in the list, so summing the pair force over the list *and* testing the exact
cut-off |d| < s_d per pair gives the all-pairs sum exactly. The engine checks the displacement
at every RK4 stage (in the compiled loop) and rebuilds when it fails. Building costs
O(N log N), each step O(N * neighbours) at fixed density; memory is O(N * neighbours).

With ``radius = inf`` (sensing_distance = inf) the list is all N(N-1)/2 pairs and never expires.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ParameterError, SimulationError
from . import tolerances as tol

__all__ = ["NeighbourList"]


class NeighbourList:
    """Pairs (``pi[p]``, ``pj[p]``), ``pi < pj``, sorted, as int32 arrays.

    Parameters
    ----------
    n : int
        Number of robots.
    radius : float
        Interaction radius (may be inf).
    skin : float, optional
        Verlet skin; default ``SKIN_FRACTION * radius``.
    """

    def __init__(self, n: int, radius: float, skin: float | None = None):
        self.n = int(n)
        self.radius = float(radius)
        if math.isinf(self.radius):
            pairs = self.n * (self.n - 1) // 2
            if pairs > tol.MAX_ALL_PAIRS:
                raise ParameterError(
                    "potential.sensing_distance", math.inf,
                    f"must be finite for n_robots = {self.n}: all-pairs interaction needs "
                    f"{pairs} pairs, more than the {tol.MAX_ALL_PAIRS} the simulator holds")
            self.skin = math.inf
        else:
            self.skin = tol.SKIN_FRACTION * self.radius if skin is None else float(skin)
        self._skin0 = self.skin
        self.builds = 0
        self.pi = np.zeros(0, dtype=np.int32)
        self.pj = np.zeros(0, dtype=np.int32)
        self.built_at = np.zeros((self.n, 2))

    def reset_skin(self) -> None:
        """Return to the initial skin (the engine doubles it only while a step needs more)."""
        self.skin = self._skin0

    @property
    def half_skin2(self) -> float:
        """(skin / 2)^2, the squared displacement allowed before the list expires."""
        return (0.5 * self.skin) ** 2

    @property
    def npairs(self) -> int:
        return int(self.pi.size)

    def build(self, P: np.ndarray) -> None:
        """Rebuild the list at positions ``P`` (N, 2)."""
        P = np.ascontiguousarray(P[:, :2], dtype=float)
        if math.isinf(self.radius):
            if self.builds == 0:
                i, j = np.triu_indices(self.n, k=1)
                self._set(i, j)
        else:
            pairs = cKDTree(P).query_pairs(self.radius + self.skin, output_type="ndarray")
            if pairs.shape[0] > tol.MAX_ALL_PAIRS * 4:
                raise SimulationError(
                    f"the neighbour list (radius {self.radius:g} + skin {self.skin:g}) would "
                    f"hold {pairs.shape[0]} pairs; the robots are too dense or move too fast "
                    "per step (reduce scenario.dt or bound tracking.v_max)")
            if pairs.size:
                # Sorted by (i, j), i < j: one sort of the key i n + j (int64: n <= 3e9).
                key = np.minimum(pairs[:, 0], pairs[:, 1]).astype(np.int64) * self.n \
                    + np.maximum(pairs[:, 0], pairs[:, 1])
                key.sort()
                self._set(key // self.n, key % self.n)
            else:
                self._set(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
        self.built_at = P.copy()
        self.builds += 1

    def _set(self, i, j) -> None:
        self.pi = np.ascontiguousarray(i, dtype=np.int32)
        self.pj = np.ascontiguousarray(j, dtype=np.int32)
        self._csr = None
        self._segments = None

    @property
    def rowptr(self) -> np.ndarray:
        """CSR row starts (N+1,): robot r's entries are ``ent[rowptr[r]:rowptr[r+1]]``."""
        return self._csr_arrays()[0]

    @property
    def ent(self) -> np.ndarray:
        """CSR entries: p >= 0 means +(pair p's value) (r = pi[p]), -p-1 means -(pair p's value)
        (r = pj[p]); each row ordered by the other robot's index (fixed, so the parallel
        gather adds in the same order as the serial scatter over the sorted pair list)."""
        return self._csr_arrays()[1]

    @property
    def csr_pair(self) -> np.ndarray:
        """CSR entries as pair indices p >= 0 (int32), aligned with :attr:`ent`."""
        return self._csr_arrays()[2]

    @property
    def csr_other(self) -> np.ndarray:
        """CSR entries as the other robot's index (int32), aligned with :attr:`ent`."""
        return self._csr_arrays()[3]

    @property
    def csr_sign(self) -> np.ndarray:
        """CSR entries' sign (float64): +1 where the row's robot is ``pi[p]``, -1 where it is
        ``pj[p]`` (f is odd in d = P_i - P_j, so robot pj[p] adds -f)."""
        return self._csr_arrays()[4]

    def _csr_arrays(self):
        if self._csr is None:
            m = self.pi.size
            rows = np.concatenate([self.pi, self.pj]).astype(np.int64)
            other = np.concatenate([self.pj, self.pi])
            code = np.concatenate([np.arange(m), -np.arange(m) - 1])
            # Row-major, each row by the other robot's index: one sort of the unique key
            # row n + other (a lexsort of the two keys is twice the work).
            order = np.argsort(rows * self.n + other)
            ent = np.ascontiguousarray(code[order], dtype=np.int32)
            rowptr = np.zeros(self.n + 1, dtype=np.int64)
            np.cumsum(np.bincount(rows, minlength=self.n), out=rowptr[1:])
            pair = np.ascontiguousarray(np.where(ent >= 0, ent, -ent - 1), dtype=np.int32)
            oth = np.ascontiguousarray(other[order], dtype=np.int32)
            sign = np.where(ent >= 0, 1.0, -1.0)

            def nonempty(x):
                return x if x.size else np.zeros(1, dtype=x.dtype)
            self._csr = (rowptr, nonempty(ent), nonempty(pair), nonempty(oth), nonempty(sign))
        return self._csr

    def valid(self, P: np.ndarray) -> bool:
        """True while every robot is within skin/2 of where the list was built."""
        if math.isinf(self.skin):
            return True
        d = P[:, :2] - self.built_at
        return bool(np.max(np.einsum("ij,ij->i", d, d), initial=0.0) <= self.half_skin2)

    def covered(self) -> float:
        """Distance below which every pair is guaranteed to be in a valid list."""
        return self.radius

    def squared_distances(self, P: np.ndarray) -> np.ndarray:
        """|P_i - P_j|^2 for every listed pair; shape (npairs,)."""
        d = P[self.pi, :2] - P[self.pj, :2]
        return np.einsum("ij,ij->i", d, d)

    def nearest_r2(self, r2: np.ndarray) -> np.ndarray:
        """Per-robot smallest squared distance over the listed pairs (inf if none); (N,)."""
        out = np.full(self.n, np.inf)
        if r2.size == 0:
            return out
        if self._segments is None:
            by_i = np.flatnonzero(np.r_[True, self.pi[1:] != self.pi[:-1]])
            order_j = np.argsort(self.pj, kind="stable")
            pj_sorted = self.pj[order_j]
            by_j = np.flatnonzero(np.r_[True, pj_sorted[1:] != pj_sorted[:-1]])
            self._segments = (by_i, order_j, by_j)
        by_i, order_j, by_j = self._segments
        out[self.pi[by_i]] = np.minimum.reduceat(r2, by_i)
        idx = self.pj[order_j][by_j]
        out[idx] = np.minimum(out[idx], np.minimum.reduceat(r2[order_j], by_j))
        return out
