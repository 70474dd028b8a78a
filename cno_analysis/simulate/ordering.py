"""Morton (Z-order) ordering of a large swarm, so that robots close in the plane sit close in
memory while the simulator integrates it (:mod:`.loop` maps the frames back)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["spatial_order"]


def _part1by1(x: np.ndarray) -> np.ndarray:
    x = x.astype(np.uint64) & np.uint64(0xFFFF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x00FF00FF)
    x = (x | (x << np.uint64(4))) & np.uint64(0x0F0F0F0F)
    x = (x | (x << np.uint64(2))) & np.uint64(0x33333333)
    x = (x | (x << np.uint64(1))) & np.uint64(0x55555555)
    return x


def spatial_order(P: np.ndarray, cell: float, keep_first: bool) -> np.ndarray:
    """A permutation putting robots that are close in the plane close in memory (Morton order
    of cells of size ``cell``), so the pair loops touch nearby memory; robot 0 stays first when
    ``keep_first`` (the leader)."""
    lo = P.min(axis=0)
    span = max(float(np.max(P.max(axis=0) - lo)), 1e-300)
    size = cell if math.isfinite(cell) and cell > 0 else span
    size = max(size, span / 65535.0)
    c = np.floor((P - lo) / size).astype(np.int64)
    key = _part1by1(c[:, 0]) | (_part1by1(c[:, 1]) << np.uint64(1))
    order = np.argsort(key, kind="stable")
    if keep_first:
        order = np.concatenate([[0], order[order != 0]])
    return order
