"""Reference paths P_r(t) of (eq. 10) and their velocities (docs/interface.md s. 3, ``[reference]``).

Each reference is a callable ``t -> (P_r (2,), P_r_dot (2,))``. These are the scenario's
definitions of the path, not formulas of the controller.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..errors import InputError

__all__ = ["Reference", "from_params", "checked", "pack"]

Reference = Callable[[float], tuple[np.ndarray, np.ndarray]]


def static(position) -> Reference:
    """P_r(t) = position."""
    p = np.array(position, dtype=float)
    z = np.zeros(2)
    return lambda t: (p.copy(), z.copy())


def line(position, velocity) -> Reference:
    """P_r(t) = position + velocity t."""
    p = np.array(position, dtype=float)
    v = np.array(velocity, dtype=float)
    return lambda t: (p + v * t, v.copy())


def circle(center, radius: float, omega: float) -> Reference:
    """P_r(t) = center + radius (cos(omega t), sin(omega t))."""
    c = np.array(center, dtype=float)

    def ref(t):
        a = omega * t
        return (c + radius * np.array([math.cos(a), math.sin(a)]),
                radius * omega * np.array([-math.sin(a), math.cos(a)]))
    return ref


def chirp() -> Reference:
    """P_r(t) = (t, sin(t^2)), the path of the paper's Fig. 4 (Sec. 4.1)."""
    return lambda t: (np.array([t, math.sin(t * t)]), np.array([1.0, 2.0 * t * math.cos(t * t)]))


def waypoints(points, speed: float) -> Reference:
    """The polyline through ``points`` at constant ``speed`` from t = 0; it stops at the last."""
    pts = np.array(points, dtype=float).reshape(-1, 2)
    seg = np.diff(pts, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    keep = length > 0
    pts = np.vstack([pts[:1], pts[1:][keep]])
    seg, length = seg[keep], length[keep]
    if len(length) == 0:
        return static(pts[0])
    arrival = np.concatenate([[0.0], np.cumsum(length)]) / speed

    def ref(t):
        if t >= arrival[-1]:
            return pts[-1].copy(), np.zeros(2)
        if t <= 0:
            k = 0
        else:
            k = int(np.searchsorted(arrival, t, side="right") - 1)
        direction = seg[k] / length[k]
        return pts[k] + direction * speed * (t - arrival[k]), direction * speed
    return ref


def from_params(reference) -> Reference:
    """The reference of a :class:`~cno_analysis.params.ReferenceParams` section."""
    kind = reference.type
    if kind == "static":
        return static(reference.position)
    if kind == "line":
        return line(reference.position, reference.velocity)
    if kind == "circle":
        return circle(reference.center, reference.radius, reference.omega)
    if kind == "chirp":
        return chirp()
    if kind == "waypoints":
        return waypoints(reference.points, reference.speed)
    raise InputError(f"reference.type: unknown reference {kind!r}")  # the params package validates first


def checked(reference: Reference) -> Reference:
    """Wrap a user callable so that a wrong return value is an InputError naming `reference`."""

    def ref(t):
        try:
            p, v = reference(t)
        except (TypeError, ValueError) as exc:
            raise InputError(f"`reference` must return (P_r, P_r_dot), each of shape (2,): "
                             f"{exc}") from None
        p = np.asarray(p, dtype=float).reshape(-1)
        v = np.asarray(v, dtype=float).reshape(-1)
        if p.shape != (2,) or v.shape != (2,):
            raise InputError(f"`reference` must return (P_r, P_r_dot) of shapes (2,), (2,); got "
                             f"{p.shape}, {v.shape} at t = {t}")
        return p, v
    return ref


def pack(ref: Reference, t: float) -> np.ndarray:
    """P_r(t) and dP_r/dt(t) of ``ref`` as one (4,) array (the backends' reference input)."""
    p, v = ref(t)
    return np.concatenate([p, v])
