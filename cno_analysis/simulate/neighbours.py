"""Neighbour pairs for the sensing cut-off of (eq. 6-7), on the Python side.

The compiled backend finds neighbours itself: sorted strips rebuilt at every RK4 stage from that
stage's positions (driver.c, "Neighbour search"), so nothing here is on its hot path and no list
can expire however fast the robots move. This module gives the same pairs to the CasADi backend
and to the metrics: every unordered pair closer than a radius, from a k-d tree
(``scipy.spatial.cKDTree.query_pairs``), or all N(N-1)/2 pairs for ``radius = inf``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ParameterError
from . import tolerances as tol

__all__ = ["pairs_within", "nearest_within", "check_all_pairs_size"]


def check_all_pairs_size(n: int, radius: float) -> None:
    """Refuse all-pairs interaction (``radius = inf``) beyond :data:`tol.MAX_ALL_PAIRS` pairs:
    every robot then senses every other and each stage costs N(N-1)/2 pair evaluations."""
    pairs = n * (n - 1) // 2
    # beyond the diagonal of the square |x|, |y| <= DIVERGENCE_BOUND every pair is sensed
    everyone = 2.0 * math.sqrt(2.0) * tol.DIVERGENCE_BOUND
    if radius > everyone and pairs > tol.MAX_ALL_PAIRS:
        raise ParameterError(
            "potential.sensing_distance", radius,
            f"must be at most {everyone:.4g} for n_robots = {n} (beyond it every robot senses "
            f"every other within the simulator's bound |x|, |y| <= {tol.DIVERGENCE_BOUND:g}): "
            f"all-pairs interaction needs {pairs} pairs, more than the {tol.MAX_ALL_PAIRS} the "
            "simulator holds")


def pairs_within(P: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(i, j), i < j, sorted by (i, j), int64: every pair with |P_i - P_j| < ``radius``
    (all pairs when ``radius`` is inf); P is (N, >= 2)."""
    P = np.ascontiguousarray(P[:, :2], dtype=float)
    n = P.shape[0]
    if math.isinf(radius):
        i, j = np.triu_indices(n, k=1)
        return i.astype(np.int64), j.astype(np.int64)
    pairs = cKDTree(P).query_pairs(radius, output_type="ndarray")
    if pairs.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    key = np.minimum(pairs[:, 0], pairs[:, 1]).astype(np.int64) * n \
        + np.maximum(pairs[:, 0], pairs[:, 1])
    key.sort()
    i, j = key // n, key % n
    d = P[i] - P[j]
    # query_pairs keeps r <= radius; the cut-off of (eq. 7) is strict
    keep = np.einsum("ij,ij->i", d, d) < radius * radius
    return i[keep], j[keep]


def nearest_within(P: np.ndarray, radius: float) -> np.ndarray:
    """Each robot's smallest squared distance to another robot if it is below ``radius``^2,
    else inf; (N,). The compiled backend returns the same quantity (``near2``)."""
    n = P.shape[0]
    out = np.full(n, np.inf)
    i, j = pairs_within(P, radius)
    if i.size:
        d = P[i, :2] - P[j, :2]
        r2 = np.einsum("ij,ij->i", d, d)
        np.minimum.at(out, i, r2)
        np.minimum.at(out, j, r2)
    return out
