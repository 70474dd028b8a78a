"""Spacing statistics of a configuration: minimum pair distance, nearest-neighbour spacings."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

__all__ = ["SpacingStats", "spacing_stats"]


@dataclass(frozen=True)
class SpacingStats:
    """Spacing of a configuration.

    Attributes
    ----------
    min_spacing : float
        Smallest pair distance (inf for one robot).
    nearest : ndarray, shape (N,)
        Each robot's nearest-neighbour distance.
    mean_nearest_spacing, median_nearest_spacing, max_nearest_spacing : float
    radius : float
        Largest distance of a robot from the centroid.
    """

    min_spacing: float
    nearest: np.ndarray
    mean_nearest_spacing: float
    median_nearest_spacing: float
    max_nearest_spacing: float
    radius: float

    def to_dict(self) -> dict:
        return {"min_spacing": self.min_spacing,
                "mean_nearest_spacing": self.mean_nearest_spacing,
                "median_nearest_spacing": self.median_nearest_spacing,
                "max_nearest_spacing": self.max_nearest_spacing,
                "radius": self.radius}


def spacing_stats(P: ArrayLike) -> SpacingStats:
    """Minimum pair distance and nearest-neighbour statistics of positions ``P`` (N, 2).

    Parameters
    ----------
    P : array_like, shape (N, 2)
        Robot positions.

    Returns
    -------
    SpacingStats
        ``min_spacing``, each robot's nearest-neighbour distance and their mean, median and
        maximum, and the radius about the centroid (inf spacings for N < 2).

    Raises
    ------
    ValueError
        ``P`` is not of shape (N, 2).

    Examples
    --------
    >>> s = spacing_stats([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    >>> s.min_spacing, s.nearest.tolist(), s.radius
    (1.0, [1.0, 1.0, 2.0], 1.6666666666666667)
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2:
        raise ValueError(f"`P` must have shape (N, 2), got {P.shape}")
    n = P.shape[0]
    radius = float(np.max(np.linalg.norm(P - P.mean(axis=0), axis=1))) if n else 0.0
    if n < 2:
        return SpacingStats(math.inf, np.full(n, math.inf), math.inf, math.inf, math.inf, radius)
    dist, _ = cKDTree(P).query(P, k=2)
    nearest = dist[:, 1]
    return SpacingStats(float(nearest.min()), nearest, float(nearest.mean()),
                        float(np.median(nearest)), float(nearest.max()), radius)
