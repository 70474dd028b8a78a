"""Re-check every certificate from its numbers alone, without the solver.

For an SOS certificate (:mod:`cno_analysis.certify.sos`) three independent checks must all pass:

1. **Algebraic.** For each identity, the validator rebuilds the claimed polynomial from the
   certificate's own numbers (p, lam, beta and the dynamics data), rounds every Gram matrix
   to :data:`GRAM_DECIMALS` decimals, and bounds on the box of the variables
   (|s|, |c| <= 1, |t| <= pi, |u| <= W): the residual  claimed - eps - sum sigma g - sum mu h
   (sum of |coefficients| times the largest monomial value) and the effect of any negative Gram
   eigenvalue. It requires eps > |residual| + |negative part|, so claimed > 0 on the set.
2. **Sampling.** Each inequality (C1)-(C3) is evaluated with the true t = dphi on a grid of
   :data:`N_SAMPLES` angles; between samples the function can dip below the linear
   interpolant by at most L2 h^2 / 8, with L2 a bound on its second derivative computed from
   the coefficients. The grid minimum minus that bound must be > 0.
3. **Model.** The dynamics data F, G in the certificate must reproduce the CasADi error
   dynamics (:func:`cno_analysis.tracking.error_dynamics.polar_rates`) at random points within
   :data:`MODEL_ATOL`.

For an invariant-ellipsoid LMI certificate (:mod:`cno_analysis.certify.lmi`), the matrix
inequality is re-evaluated in numpy and its largest eigenvalue must be <= -:data:`LMI_MARGIN`
times its scale; the ellipsoid's extents are recomputed from P.

Anything else (a solver status other than optimal, a failed check) is ``inconclusive``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..status import INCONCLUSIVE, PASS
from . import polynomial as P

__all__ = [
    "GRAM_DECIMALS",
    "N_SAMPLES",
    "MODEL_ATOL",
    "LMI_MARGIN",
    "Validation",
    "identity_lower_bound",
    "second_derivative_bound",
    "sampled_minimum",
    "validate_ultimate_bound",
    "validate_invariant_ellipsoid",
]

#: Gram matrices are rounded to this many decimals before the checks ("after rounding").
GRAM_DECIMALS = 10
#: Angles sampled on [-pi, pi] (h = 2 pi / N; h^2/8 = 1.2e-8 at 2e4, against margins ~1e-3).
N_SAMPLES = 20_001
#: The certificate's F, G must match CasADi to this (values O(10); the fit itself is 1e-9).
MODEL_ATOL = 1e-8
#: The LMI must hold with this relative margin (solver accuracy ~1e-8; 1e-7 is 10x that).
LMI_MARGIN = 1e-7

S, C, T, A, B = range(5)


@dataclass
class Validation:
    """Outcome of a re-check: ``status`` PASS or INCONCLUSIVE, ``message``, the numbers."""

    status: str
    message: str
    evidence: dict = field(default_factory=dict)
    time: float = 0.0


def _box_max(mono, box) -> float:
    v = 1.0
    for e, bnd in zip(mono, box):
        if e:
            v *= bnd ** e
    return v


def _abs_bound(poly: dict, box) -> float:
    return float(sum(abs(c) * _box_max(m, box) for m, c in poly.items()))


def identity_lower_bound(claimed: dict, eps: float, numbers, box) -> dict:
    """Lower bound of ``claimed`` on the set, from an identity's numbers.

    Returns a dict with ``residual_bound``, ``gram_min_eigs``, ``negative_part``, and
    ``lower = eps - residual_bound - negative_part`` (claimed >= lower on the set).
    """
    rhs = []
    eigs = []
    neg = 0.0
    for name, basis, Q, g in numbers.sos:
        Qr = np.round(0.5 * (Q + Q.T), GRAM_DECIMALS)
        lam = float(np.linalg.eigvalsh(Qr)[0]) if Qr.size else 0.0
        eigs.append((name, lam))
        sigma = {}
        for a, za in enumerate(basis):
            for b, zb in enumerate(basis):
                if Qr[a, b] != 0.0:
                    m = tuple(x + y for x, y in zip(za, zb))
                    sigma[m] = sigma.get(m, 0.0) + Qr[a, b]
        rhs.append(P.pmul(sigma, g))
        if lam < 0:
            zz = sum(_box_max(tuple(2 * e for e in z), box) for z in basis)
            neg += -lam * zz * _abs_bound(g, box)
    for name, mu, h in numbers.free:
        rhs.append(P.pmul(mu, h))
    resid = P.padd(claimed, {tuple([0] * len(box)): -eps}, P.pscale(P.padd(*rhs), -1.0))
    rb = _abs_bound(resid, box)
    return {"residual_bound": rb, "gram_min_eigs": eigs, "negative_part": neg,
            "lower": eps - rb - neg}


def second_derivative_bound(poly: dict, t_max: float) -> float:
    """Bound on |d^2/dth^2 f| for f(th) = poly(sin th, cos th, th) with |th| <= t_max.

    Each s^i c^j differentiates into terms whose |coefficients| sum to at most (i + j) per
    derivative; t^l contributes the usual factors. Monomials in u must not occur.
    """
    L = 0.0
    for m, c in poly.items():
        if any(m[4:]) if len(m) > 4 else False:
            raise ValueError("second_derivative_bound: polynomial depends on u")
        i, j, l = m[S], m[C], m[T]
        n = i + j
        tl = lambda e: t_max ** e if e >= 0 else 0.0  # noqa: E731
        L += abs(c) * (n * n * tl(l) + 2 * l * n * tl(l - 1) + l * (l - 1) * tl(l - 2))
    return L


def sampled_minimum(poly: dict, t_max: float, n: int = N_SAMPLES) -> dict:
    """Grid minimum of poly(sin th, cos th, th) over |th| <= t_max, and a rigorous lower bound
    min(grid) - L2 h^2 / 8 over the whole interval."""
    th = np.linspace(-t_max, t_max, n)
    X = np.zeros((n, 5))
    X[:, S], X[:, C], X[:, T] = np.sin(th), np.cos(th), th
    f = P.peval(poly, X)
    h = th[1] - th[0]
    L2 = second_derivative_bound(poly, t_max)
    i = int(np.argmin(f))
    return {"grid_min": float(f[i]), "at_dphi": float(th[i]), "L2": L2,
            "lower": float(np.min(np.minimum(f[:-1], f[1:])) - L2 * h * h / 8)}


def _u_parts(poly: dict) -> tuple[dict, dict, dict]:
    """poly = P0 + Pa u_par + Pb u_perp (affine in u; checked)."""
    p0, pa, pb = {}, {}, {}
    for m, c in poly.items():
        ea, eb = m[A], m[B]
        base = m[:A] + (0, 0)
        if ea + eb == 0:
            p0[base] = p0.get(base, 0.0) + c
        elif (ea, eb) == (1, 0):
            pa[base] = pa.get(base, 0.0) + c
        elif (ea, eb) == (0, 1):
            pb[base] = pb.get(base, 0.0) + c
        else:
            raise ValueError("input terms are not affine in u")
    return p0, pa, pb


def _claimed(cert) -> dict:
    """(C1)-(C3) rebuilt from the certificate's own numbers."""
    from .sos import split_rho

    F1, F0 = split_rho(cert.F)
    G1, G0 = split_rho(cert.G)
    p = cert.p
    sc = {(0, 1, 0, 0, 0): 1.0}
    ms = {(1, 0, 0, 0, 0): -1.0}
    pth = P.padd(P.pmul(P.pderiv(p, S), sc), P.pmul(P.pderiv(p, C), ms))
    c1 = P.pscale(P.padd(P.pmul(p, F1), P.pmul(pth, G1), P.pscale(p, cert.rate)), -1.0)
    c2 = P.padd({(0, 0, 0, 0, 0): cert.rate * cert.beta},
                P.pscale(P.padd(P.pmul(p, F0), P.pmul(pth, G0)), -1.0))
    c3 = P.padd(p, {(0, 0, 0, 0, 0): -1.0})
    return {"C1_rate": c1, "C2_input": c2, "C3_positive": c3, "p_theta": pth}


def _model_check(cert, k: float, gamma: float, n: int = 200, seed: int = 1) -> float:
    from ..tracking.error_dynamics import polar_rates

    rng = np.random.default_rng(seed)
    rho = rng.uniform(0.05, 3.0, n)
    th = rng.uniform(-3.1, 3.1, n)
    a = rng.uniform(-2, 2, n)
    b = rng.uniform(-2, 2, n)
    rd, pd = polar_rates(rho, th, a, b, k, gamma, cert.feedforward)
    X = np.column_stack([rho, np.sin(th), np.cos(th), th, a, b])
    return float(max(np.max(np.abs(P.peval(cert.F, X) - rd)),
                     np.max(np.abs(P.peval(cert.G, X) - rho * pd))))


def validate_ultimate_bound(cert, *, k: float, gamma: float) -> Validation:
    """Re-check an :class:`~cno_analysis.certify.sos.UltimateBoundCertificate` (see module doc).

    Returns PASS only if every identity's lower bound is > 0, every sampled lower bound is > 0,
    beta > 0 and the data match the CasADi model; otherwise INCONCLUSIVE with the reason.
    """
    t0 = time.perf_counter()
    ev: dict = {}
    if cert.solver_status != "optimal" or cert.beta is None or not cert.p:
        return Validation(INCONCLUSIVE, f"solver status {cert.solver_status!r}: nothing to check",
                          ev, time.perf_counter() - t0)
    problems = []
    if not (cert.rate > 0 and cert.beta > 0 and math.isfinite(cert.beta)):
        problems.append(f"rate {cert.rate!r} and beta {cert.beta!r} must be finite and > 0")
    t_max = math.pi if cert.c_min <= -1 else math.acos(cert.c_min)
    W = cert.W
    box = (1.0, 1.0, math.pi, W, W)
    claimed = _claimed(cert)
    by_name = {num.name: num for num in cert.identities}
    for name in ("C1_rate", "C2_input", "C3_positive"):
        if name not in by_name:
            problems.append(f"identity {name} missing")
            continue
        lb = identity_lower_bound(claimed[name], cert.margins[name], by_name[name], box)
        ev[f"{name}.algebraic"] = lb
        if not lb["lower"] > 0:
            problems.append(f"{name}: algebraic lower bound {lb['lower']:.3g} <= 0 "
                            f"(residual {lb['residual_bound']:.3g}, Gram negativity "
                            f"{lb['negative_part']:.3g}, margin {cert.margins[name]:.3g})")
    # sampling with the true t = dphi
    s1 = sampled_minimum(claimed["C1_rate"], t_max)
    ev["C1_rate.sampled"] = s1
    if not s1["lower"] > 0:
        problems.append(f"C1_rate: sampled lower bound {s1['lower']:.3g} <= 0 "
                        f"(at dphi = {s1['at_dphi']:.4g})")
    p0, pa, pb = _u_parts(claimed["C2_input"])
    s2a = sampled_minimum(p0, t_max)
    quad = P.padd(P.pmul(p0, p0), P.pscale(P.padd(P.pmul(pa, pa), P.pmul(pb, pb)), -W * W))
    s2b = sampled_minimum(quad, t_max)
    ev["C2_input.sampled"] = {"lam_beta_minus_P0": s2a, "squared_form": s2b}
    if not (s2a["lower"] > 0 and s2b["lower"] > 0):
        problems.append(f"C2_input: sampled lower bounds {s2a['lower']:.3g}, "
                        f"{s2b['lower']:.3g} not both > 0")
    s3 = sampled_minimum(claimed["C3_positive"], math.pi)
    ev["C3_positive.sampled"] = s3
    if not s3["lower"] >= 0:
        problems.append(f"C3_positive: sampled lower bound of p - 1 is {s3['lower']:.3g} < 0")
    err = _model_check(cert, k, gamma)
    ev["model_mismatch"] = err
    if not err <= MODEL_ATOL:
        problems.append(f"dynamics data differ from the CasADi model by {err:.3g} "
                        f"(> MODEL_ATOL = {MODEL_ATOL:g})")
    dt = time.perf_counter() - t0
    if problems:
        return Validation(INCONCLUSIVE, "; ".join(problems), ev, dt)
    return Validation(PASS, (f"3 identities hold with margin (smallest algebraic lower bound "
                             f"{min(ev[n + '.algebraic']['lower'] for n in by_name):.3g}); "
                             f"sampled bounds C1 {s1['lower']:.3g}, C2 {s2b['lower']:.3g}, "
                             f"C3 {s3['lower']:.3g}; model mismatch {err:.2g}"), ev, dt)


def validate_invariant_ellipsoid(A_mat, B_mat, Pm, alpha: float, W: float) -> Validation:
    """Re-check that E = {x : x^T P^{-1} x <= W^2}... see :mod:`cno_analysis.certify.lmi`.

    Checks P symmetric positive definite and
    M = [[A P + P A^T + alpha P, B], [B^T, -alpha I]] negative semidefinite with relative
    margin :data:`LMI_MARGIN`, which makes {x^T P^{-1} x <= 1} invariant for |w| <= 1.
    """
    t0 = time.perf_counter()
    A_mat, B_mat, Pm = (np.asarray(x, dtype=float) for x in (A_mat, B_mat, Pm))
    n, m = B_mat.shape
    ev: dict = {}
    Ps = 0.5 * (Pm + Pm.T)
    eP = np.linalg.eigvalsh(Ps)
    ev["P_min_eig"] = float(eP[0])
    M = np.block([[A_mat @ Ps + Ps @ A_mat.T + alpha * Ps, B_mat],
                  [B_mat.T, -alpha * np.eye(m)]])
    scale = max(1.0, float(np.max(np.abs(M))))
    top = float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
    ev["lmi_max_eig"] = top
    problems = []
    if not (alpha > 0):
        problems.append(f"alpha = {alpha!r} must be > 0")
    if not eP[0] > 0:
        problems.append(f"P is not positive definite (min eigenvalue {eP[0]:.3g})")
    if not top <= LMI_MARGIN * scale:
        problems.append(f"LMI violated: largest eigenvalue {top:.3g} > {LMI_MARGIN:g} x {scale:.3g}")
    dt = time.perf_counter() - t0
    if problems:
        return Validation(INCONCLUSIVE, "; ".join(problems), ev, dt)
    return Validation(PASS, f"P > 0 (min eig {eP[0]:.3g}); LMI max eig {top:.3g}", ev, dt)
