"""Thin numpy views of the CasADi model: batched evaluation with numpy arrays in and out.

These functions only reshape; every formula comes from :mod:`cno_analysis.model.symbolic`.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from . import symbolic as sym

__all__ = ["theta", "pair_force_batch", "pair_force_batch_vm", "pair_potential_batch",
           "pair_potential_batch_vm", "radial", "radial_vm",
           "n_robot_force", "n_robot_energy"]


def theta(potential) -> np.ndarray:
    """``[c_a, l_a, c_r, l_r]`` as a float array, from a PotentialParams."""
    return np.asarray(sym.potential_vector(potential), dtype=float)


@functools.lru_cache(maxsize=64)
def _mapped(name: str, m: int) -> ca.Function:
    return getattr(sym, name)().map(m, "serial")


def _as_rows(d, width: int, what: str) -> np.ndarray:
    a = np.asarray(d, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"`{what}` must have shape (M, {width}), got {np.shape(d)}")
    return a


def pair_force_batch(d, potential) -> tuple[np.ndarray, np.ndarray]:
    """Pair force (eq. 7) and its Jacobian for M relative positions.

    Parameters
    ----------
    d : array_like, shape (M, 2)
        Relative positions P_i - P_j.
    potential : PotentialParams

    Returns
    -------
    f : ndarray, shape (M, 2)
    jacobian : ndarray, shape (M, 2, 2)
        df/dd for each row.
    """
    a = _as_rows(d, 2, "d")
    m = a.shape[0]
    if m == 0:
        return np.zeros((0, 2)), np.zeros((0, 2, 2))
    lib = _compiled_pair_terms()
    if lib is not None:   # the C build: the VM's bits (tests/test_pair_fast_paths.py), ~20x
        _, f, jac = lib.pair_batch(a, theta(potential))
        return f, jac
    return pair_force_batch_vm(a, potential)


def pair_force_batch_vm(d, potential) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pair_force_batch` on CasADi's virtual machine, the reference."""
    a = _as_rows(d, 2, "d")
    m = a.shape[0]
    if m == 0:
        return np.zeros((0, 2)), np.zeros((0, 2, 2))
    th = np.tile(theta(potential)[:, None], (1, m))
    f, jac = _mapped("pair_force", m)(a.T, th)
    f = np.asarray(f).T
    jac = np.asarray(jac).reshape(2, m, 2).transpose(1, 0, 2)  # [J_1 J_2 ...] side by side
    return f, jac


@functools.cache
def _compiled_pair_terms():
    """The C build of the pair terms (:mod:`.compiled`), or ``None`` without a C compiler."""
    from .compiled import CompilerUnavailable, load

    try:
        return load()
    except CompilerUnavailable:
        return None


def pair_potential_batch(d, potential) -> np.ndarray:
    """Pair energy u(|d|) for M relative positions; shape (M,).

    Evaluated by the C build of the pair terms (:func:`.compiled.load`; its u has the mapped
    Function's bits, tested in ``tests/test_pair_fast_paths.py``), or the mapped CasADi Function
    without a C compiler.
    """
    a = _as_rows(d, 2, "d")
    m = a.shape[0]
    if m == 0:
        return np.zeros(0)
    lib = _compiled_pair_terms()
    if lib is not None:
        return lib.pair_batch(a, theta(potential))[0]
    return pair_potential_batch_vm(a, potential)


def pair_potential_batch_vm(d, potential) -> np.ndarray:
    """:func:`pair_potential_batch` on CasADi's virtual machine, the reference."""
    a = _as_rows(d, 2, "d")
    m = a.shape[0]
    if m == 0:
        return np.zeros(0)
    th = np.tile(theta(potential)[:, None], (1, m))
    return np.asarray(_mapped("pair_potential", m)(a.T, th)).ravel()


@functools.cache
def _compiled_radial():
    """The C build of :func:`~.symbolic.radial_profile`, or ``None`` without a C compiler."""
    from .compiled import CompilerUnavailable
    from .compiled_radial import load

    try:
        return load()
    except CompilerUnavailable:
        return None


def radial(r, potential) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """u(r), u'(r), u''(r) at the distances ``r`` (any shape), by automatic differentiation.

    Evaluated by the C build of :func:`~.symbolic.radial_profile`
    (:mod:`.compiled_radial`, the same bits, ~20x faster), or by :func:`radial_vm` when no C
    compiler is available.
    """
    lib = _compiled_radial()
    if lib is None:
        return radial_vm(r, potential)
    rr = np.asarray(r, dtype=float)
    if rr.size == 0:
        z = np.zeros_like(rr)
        return z, z, z
    return lib.radial(rr, theta(potential))


def radial_vm(r, potential) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`radial` on CasADi's virtual machine (the mapped Function), the reference."""
    rr = np.asarray(r, dtype=float)
    flat = rr.ravel()
    m = flat.size
    if m == 0:
        z = np.zeros_like(rr)
        return z, z, z
    th = np.tile(theta(potential)[:, None], (1, m))
    u, du, d2u = _mapped("radial_profile", m)(flat[None, :], th)
    return tuple(np.asarray(x).reshape(rr.shape) for x in (u, du, d2u))


def n_robot_force(P, potential) -> np.ndarray:
    """Formation force of (eq. 7) with the sensing cut-off, for positions ``P`` of shape (N, 2)."""
    a = _as_rows(P, 2, "P")
    n = a.shape[0]
    F = sym.n_robot_force(n)(a.T, theta(potential), potential.sensing_distance)
    return np.asarray(F).T.reshape(n, 2)


def n_robot_energy(P, potential) -> float:
    """Interaction energy (1/2) sum_{i != j} u over sensed pairs, for ``P`` of shape (N, 2)."""
    a = _as_rows(P, 2, "P")
    n = a.shape[0]
    return float(sym.n_robot_energy(n)(a.T, theta(potential), potential.sensing_distance))
