"""Polar tracking-error dynamics of one robot (eq. 3-4), from the CasADi model, never retyped.

The robot is placed at the origin with heading ``phi``; the target P_d sits at distance ``rho``
and bearing ``phi + dphi`` and moves with velocity u. The law (eq. 4) and the kinematics (eq. 3)
are the Functions of :mod:`cno_analysis.model.symbolic`; the rates of rho and dphi are the
directional derivatives of the law's own outputs ``rho`` and ``dphi`` (functions of q and P_d)
along (q_dot, u). ``proofs/tracking.md`` derives the closed forms these must equal::

    rho'  = -gamma rho cos^2(dphi) + u_par
    dphi' = -k dphi                                     (exact feed-forward)
    dphi' = -k dphi + gamma sin(dphi) cos(dphi) + u_perp / rho   (no feed-forward)

with u = u_par e + u_perp e_perp, e the unit vector from robot to target and e_perp = R(pi/2) e.

Convention at rho = 0 (used by the law, the simulator and the certificates alike): the bearing
is undefined there; the CasADi law takes atan2(0, 0) = 0, and the certificates never need a
value, because every Lyapunov function they use vanishes at rho = 0 (V = rho p(dphi),
V = rho / f(dphi)), so the jump of dphi when a target passes through the robot leaves V
continuous. The exact feed-forward dphi_d/dt = u_perp / rho + gamma sin cos is unbounded as
rho -> 0 unless u_perp -> 0.

For the certificates, :func:`polar_polynomial_data` obtains the polynomial form of ``F = rho'``
and ``G = rho dphi'`` in (rho, s, c, t, u_par, u_perp), s = sin dphi, c = cos dphi, t = dphi, by
fitting the CasADi values on a monomial basis that is unique modulo s^2 + c^2 = 1, refuses the
fit unless it reproduces CasADi to :data:`POLY_FIT_ATOL`, and then snaps each coefficient to the
exact parameter it equals (0, +-1, +-k, +-gamma), so that a proof about the polynomial is a
proof about the model with the given floats, not about a least-squares neighbour of it.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .._blas import limited
from . import symbolic as sym

__all__ = [
    "POLY_FIT_ATOL",
    "POLY_VARS",
    "feedforward_flag",
    "polar_error_dynamics",
    "polar_rates",
    "PolarPolynomials",
    "polar_polynomial_data",
    "split_rho",
    "trig_monomials",
    "SNAP_RTOL",
]

#: The fitted polynomial must reproduce CasADi within this absolute error (values are O(10..100)
#: at the sample points; 1e-9 leaves ~1e5 ulps for the least-squares solve).
POLY_FIT_ATOL = 1e-9

#: Variables of the polynomial data, in order.
POLY_VARS = ("rho", "s", "c", "t", "u_par", "u_perp")


def feedforward_flag(tracking) -> float:
    """1.0 for ``feedforward = "exact"``, 0.0 for ``"none"`` (the law's ``feedforward`` input)."""
    return 1.0 if tracking.feedforward == "exact" else 0.0


def _rates_of_law_outputs(q, P_d, u, gains, ff, names):
    """d/dt of the law's outputs ``names`` (functions of q, P_d) along (eq. 3) and the target."""
    law = sym.tracking_law()
    out = law(q=q, P_d=P_d, P_d_dot=u, gains=gains, feedforward=ff)
    q_dot = sym.unicycle()(q, out["v"], out["w"])
    z = ca.SX.sym("z", 5)
    zo = law(q=z[0:3], P_d=z[3:5], P_d_dot=ca.SX.zeros(2), gains=gains, feedforward=ff)
    jac = ca.Function("law_output_jacobian", [z, gains, ff],
                      [ca.jacobian(ca.vertcat(*[zo[n] for n in names]), z)])
    J = jac(ca.vertcat(q, P_d), gains, ff)
    return ca.mtimes(J, ca.vertcat(q_dot, u)), out


@functools.cache
def polar_error_dynamics() -> ca.Function:
    """Rates (rho', dphi') of the tracking error, from (eq. 3) and (eq. 4).

    Inputs ``rho``, ``dphi`` (the error), ``u_bearing`` (2,) = (u_par, u_perp) the target
    velocity in the bearing frame (e, e_perp), ``gains`` = (k, gamma), ``feedforward`` (1 or 0),
    ``phi`` the robot heading (the rates do not depend on it; kept to test that invariance).
    Outputs ``rho_dot``, ``dphi_dot``, and the commands ``v``, ``w``.
    """
    rho = ca.SX.sym("rho")
    dphi = ca.SX.sym("dphi")
    ub = ca.SX.sym("u_bearing", 2)
    gains = ca.SX.sym("gains", 2)
    ff = ca.SX.sym("feedforward")
    phi = ca.SX.sym("phi")
    bearing = phi + dphi
    e = ca.vertcat(ca.cos(bearing), ca.sin(bearing))
    e_perp = ca.vertcat(-ca.sin(bearing), ca.cos(bearing))
    q = ca.vertcat(0, 0, phi)
    P_d = rho * e
    u = ub[0] * e + ub[1] * e_perp
    rates, out = _rates_of_law_outputs(q, P_d, u, gains, ff, ("rho", "dphi"))
    return ca.Function("polar_error_dynamics", [rho, dphi, ub, gains, ff, phi],
                       [rates[0], rates[1], out["v"], out["w"]],
                       ["rho", "dphi", "u_bearing", "gains", "feedforward", "phi"],
                       ["rho_dot", "dphi_dot", "v", "w"])


@functools.lru_cache(maxsize=16)
def _polar_mapped(m: int) -> ca.Function:
    return polar_error_dynamics().map(m, "serial")


def polar_rates(rho, dphi, u_par, u_perp, k: float, gamma: float, feedforward: float,
                phi=0.0) -> tuple[np.ndarray, np.ndarray]:
    """(rho', dphi') of :func:`polar_error_dynamics` on numpy arrays (broadcast, shape kept).

    Examples
    --------
    >>> r, p = polar_rates(0.5, 0.0, 1.0, 0.0, 5.0, 5.0, 1.0)
    >>> float(r), float(p)            # -gamma rho + u_par, -k dphi
    (-1.5, 0.0)
    """
    arrs = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (rho, dphi, u_par, u_perp,
                                                                         phi)))
    shape = arrs[0].shape
    flat = [a.ravel() for a in arrs]
    m = flat[0].size
    if m == 0:
        return np.zeros(shape), np.zeros(shape)
    f = _polar_mapped(m)
    gains = np.tile(np.array([[k], [gamma]]), (1, m))
    res = f(flat[0][None, :], flat[1][None, :], np.vstack([flat[2], flat[3]]), gains,
            np.full((1, m), float(feedforward)), flat[4][None, :])
    return np.asarray(res[0]).reshape(shape), np.asarray(res[1]).reshape(shape)


# ----------------------------------------------------------------------------- polynomial data


def trig_monomials(nvars: int, degree: int, c_index: int) -> list[tuple[int, ...]]:
    """Monomials of total degree <= ``degree`` in ``nvars`` variables with the exponent of the
    variable ``c_index`` (c = cos) at most 1: a basis unique modulo s^2 + c^2 = 1."""
    out = []
    for exps in itertools.product(range(degree + 1), repeat=nvars):
        if sum(exps) <= degree and exps[c_index] <= 1:
            out.append(exps)
    return sorted(out, key=lambda e: (sum(e), e))


@dataclass(frozen=True)
class PolarPolynomials:
    """Polynomial form of the polar error dynamics in :data:`POLY_VARS`.

    ``F`` = rho' and ``G`` = rho dphi' as dicts {exponent tuple: coefficient}; exact on
    s^2 + c^2 = 1, t = dphi (the fit's worst error ``residual`` is at most
    :data:`POLY_FIT_ATOL`). Both are affine in rho (checked), which the certificates use.
    """

    F: dict
    G: dict
    residual: float
    k: float
    gamma: float
    feedforward: float


def _eval_poly(poly: dict, X: np.ndarray) -> np.ndarray:
    out = np.zeros(X.shape[0])
    for mono, coef in poly.items():
        out += coef * np.prod(X ** np.array(mono), axis=1)
    return out


def polar_polynomial_data(k: float, gamma: float, feedforward: float,
                          n_samples: int = 400, seed: int = 0) -> PolarPolynomials:
    """Fit F = rho' and G = rho dphi' from CasADi on polynomials in (rho, s, c, t, u_par, u_perp).

    Cached per arguments; each call returns fresh dicts, so a caller cannot alter what the
    next one receives.

    Raises
    ------
    ValueError
        If the fit misses CasADi by more than :data:`POLY_FIT_ATOL` (the dynamics would not be
        polynomial of degree <= 3 in these variables) or is not affine in rho.
    """
    data = _polar_polynomial_data(float(k), float(gamma), float(feedforward), n_samples, seed)
    return PolarPolynomials(F=dict(data.F), G=dict(data.G), residual=data.residual, k=data.k,
                            gamma=data.gamma, feedforward=data.feedforward)


@functools.lru_cache(maxsize=64)
def _polar_polynomial_data(k, gamma, feedforward, n_samples, seed) -> PolarPolynomials:
    rng = np.random.default_rng(seed)
    rho = rng.uniform(0.1, 3.0, n_samples)
    th = rng.uniform(-3.1, 3.1, n_samples)
    a = rng.uniform(-2.0, 2.0, n_samples)
    b = rng.uniform(-2.0, 2.0, n_samples)
    rd, pd = polar_rates(rho, th, a, b, k, gamma, feedforward)
    basis = trig_monomials(6, 3, c_index=2)
    with limited():
        # a 400 x 84 least-squares fit: OpenBLAS threads only busy-wait on a shared machine
        # (measured 0.03 s with one thread, 0.2-2.7 s with two under load)
        return _fit(k, gamma, feedforward, rho, th, a, b, rd, pd, basis)


def _fit(k, gamma, feedforward, rho, th, a, b, rd, pd, basis) -> PolarPolynomials:
    X = np.column_stack([rho, np.sin(th), np.cos(th), th, a, b])
    M = np.column_stack([np.prod(X ** np.array(m), axis=1) for m in basis])
    polys = []
    worst = 0.0
    for target in (rd, rho * pd):
        # The basis is ill-conditioned (t, s, c are nearly collinear near 0): fit, keep the
        # support of the clearly non-zero terms, refit on it. The residual check below is what
        # makes the result trustworthy, not the support heuristic.
        coef, *_ = np.linalg.lstsq(M, target, rcond=None)
        scale = max(1.0, float(np.max(np.abs(coef))))
        support = [i for i, cf in enumerate(coef) if abs(cf) > 1e-6 * scale]
        coef_s, *_ = np.linalg.lstsq(M[:, support], target, rcond=None)
        poly = {basis[i]: float(cf) for i, cf in zip(support, coef_s)}
        worst = max(worst, float(np.max(np.abs(_eval_poly(poly, X) - target))))
        if any(m[0] > 1 for m in poly):
            raise ValueError("polar error dynamics are not affine in rho")
        polys.append(poly)
    if worst > POLY_FIT_ATOL:
        raise ValueError(f"polynomial fit of the CasADi error dynamics misses by {worst:.3g} "
                         f"(> POLY_FIT_ATOL = {POLY_FIT_ATOL:g})")
    F, G = (_snap(poly, k, gamma) for poly in polys)
    # the snapped data must reproduce CasADi as well as the fit did
    snapped = max(float(np.max(np.abs(_eval_poly(F, X) - rd))),
                  float(np.max(np.abs(_eval_poly(G, X) - rho * pd))))
    if snapped > POLY_FIT_ATOL:
        raise ValueError(f"the error dynamics snapped to their parameters miss CasADi by "
                         f"{snapped:.3g} (> POLY_FIT_ATOL = {POLY_FIT_ATOL:g})")
    return PolarPolynomials(F=F, G=G, residual=max(worst, snapped), k=k, gamma=gamma,
                            feedforward=feedforward)


#: A fitted coefficient is snapped to a parameter value within this relative distance.
SNAP_RTOL = 1e-7


def _snap(poly: dict, k: float, gamma: float) -> dict:
    """Replace each fitted coefficient by the exact value it approximates among 0, +-1, +-k,
    +-gamma (the only numbers the law (eq. 4) puts into the error dynamics).

    Raises
    ------
    ValueError
        If a coefficient is none of them: the dynamics would not have the structure the
        certificates' proofs assume.
    """
    out = {}
    candidates = (1.0, -1.0, k, -k, gamma, -gamma)
    for mono, coef in poly.items():
        scale = max(1.0, abs(coef))
        if abs(coef) <= SNAP_RTOL * max(1.0, k, gamma):
            continue
        best = min(candidates, key=lambda v: abs(v - coef))
        if abs(best - coef) > SNAP_RTOL * scale:
            raise ValueError(f"error-dynamics coefficient {coef!r} of monomial {mono} is not one "
                             f"of 0, +-1, +-k, +-gamma")
        out[mono] = out.get(mono, 0.0) + best
    return out


def split_rho(poly6: dict) -> tuple[dict, dict]:
    """Split a polynomial in :data:`POLY_VARS`, affine in rho, into (coefficient of rho, rest),
    each over (s, c, t, u_par, u_perp)."""
    p1, p0 = {}, {}
    for m, c in poly6.items():
        if m[0] > 1:
            raise ValueError("polynomial is not affine in rho")
        (p1 if m[0] == 1 else p0)[tuple(m[1:])] = c
    return p1, p0
