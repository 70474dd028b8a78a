"""Grid-LP builder of the rho p certificate without feed-forward (``proofs/tracking.md`` s. 6a).

Without feed-forward the heading error obeys rho dphi' = rho G1 + u_perp, so a target can push
dphi, and no envelope V = rho / f with a bound linear in f exists (the input enters through
f' / f). The rho p certificate of :mod:`~cno_analysis.certify.verify` does apply: V = rho p
with, on [-pi, pi],

    (C1) -(p F1 + p' G1 + lam p) > 0,   (C2) lam beta >= |(p, p')|,   (C3) p > 1,

and then lim sup rho <= W beta. For a fixed rate lam these are *linear* in p, with p an even
cosine series p = sum_n a_n cos(n dphi) (a polynomial in c = cos dphi: cos(n dphi) = T_n(c))
and |(p, p')| <= z written as z >= sec(pi / m) (p cos t_j + p' sin t_j) on m directions t_j
(the regular m-gon around the unit circle). This module minimises beta = z / lam by a linear
program on a grid of [0, pi] (HiGHS through :func:`scipy.optimize.linprog`) for each lam of a
log-scan refined by golden sections, and returns the best proposal. F1 and G1 are the CasADi
model's (:func:`~cno_analysis.model.polar.polar_rates` at rho = 1, u = 0). The grid answer is
only a proposal: :func:`~cno_analysis.certify.verify.prove` decides.

Compared with the degree-4 SOS program (:mod:`~cno_analysis.certify.sos`), which fixes lam in
[0.02 gamma, gamma], the cosine series of degree 12 reaches the small rates that small
k / gamma needs (the heading error then settles near pi / 2, where rho decays at a rate of
order k^2 / gamma), and is 2-25 % tighter where both prove (k / gamma from 0.25 to 100).
"""

from __future__ import annotations

import math

import numpy as np

from .attempts import first_proved
from .problem import TrackingProblem
from .verify import RhoPCertificate, prove

__all__ = ["ATTEMPTS", "MARGIN", "DIRECTIONS", "build_cosine_lp", "certify_cosine_lp"]

#: Relative slack demanded on the grid (C1 >= MARGIN p, z >= (1 + MARGIN) sup, p >= 1 + MARGIN)
#: so that the conditions hold between grid points and on the proof's balls.
MARGIN = 2e-3
#: Directions of the input polygon for (C2).
DIRECTIONS = 16
#: (degree of the cosine series, grid points on [0, pi]) tried in turn: (12, 200) proves
#: k / gamma from 0.05 to 100 in ~1 s, (12, 400) down to 0.03 in ~3 s; degree 20 on 1200
#: points took 23 s and still failed at 0.01, so it is not tried.
ATTEMPTS = ((12, 200), (12, 400))
#: The rate lam / gamma is scanned on [LAM_FLOOR min(1, (k / gamma)^2), 1] in log scale.
LAM_FLOOR = 1e-4
_SCAN = 9
_GOLDEN_STEPS = 10


def _model_rates(problem: TrackingProblem, theta: np.ndarray):
    """(F1, G1) of the error dynamics on ``theta``, divided by gamma (unit rates)."""
    from ..model.polar import polar_rates

    zero = np.zeros_like(theta)
    F1, G1 = polar_rates(np.ones_like(theta), theta, zero, zero, problem.k, problem.gamma,
                         problem.flag)
    return F1 / problem.gamma, G1 / problem.gamma


def _grid(n: int) -> np.ndarray:
    # denser near 0 and pi, where p and the dynamics vary fastest
    return math.pi * (1.0 - np.cos(np.linspace(0.0, math.pi, n))) / 2.0


def _input_rows(B, D) -> np.ndarray:
    """(C2)'s rows, independent of the rate: (1 + MARGIN) sec(pi / m) (p cos t_j + p' sin t_j)."""
    t = 2 * math.pi * np.arange(DIRECTIONS) / DIRECTIONS
    sec = (1.0 + MARGIN) / math.cos(math.pi / DIRECTIONS)
    return np.vstack([(B * math.cos(tj) + D * math.sin(tj)) * sec for tj in t])


def _solve_lp(B, D, A2, f1, g1, lam: float):
    """min z over (a, z) at the unit rate ``lam``; (beta = z / lam, a) or (inf, None)."""
    from scipy.optimize import linprog

    m, n = B.shape
    # (C1): -(p f1 + p' g1 + lam p) >= MARGIN p
    C1 = -(B * (f1 + lam + MARGIN)[:, None] + D * g1[:, None])
    zeros = np.zeros((m, 1))
    A_ub = np.vstack([np.hstack([-C1, zeros]),
                      np.hstack([A2, -np.ones((A2.shape[0], 1))]),
                      np.hstack([-B, zeros])])
    b_ub = np.concatenate([np.zeros(m), np.zeros(A2.shape[0]), -(1.0 + MARGIN) * np.ones(m)])
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * n + [(0, None)],
                  method="highs")
    if res.status != 0 or res.x is None:
        return math.inf, None
    return float(res.x[-1]) / lam, np.asarray(res.x[:-1], float)


def build_cosine_lp(problem: TrackingProblem, *, degree: int = ATTEMPTS[0][0],
                    grid: int = ATTEMPTS[0][1]) -> RhoPCertificate | None:
    """The best grid-LP proposal for ``problem`` (feed-forward ``none``) at W = 1, or None
    when no rate gives a feasible LP."""
    from numpy.polynomial import chebyshev

    if problem.feedforward != "none":
        raise ValueError("the cosine-series LP is for feed-forward 'none' (exact feed-forward: "
                         "the envelope certificate)")
    th = _grid(grid)
    n = np.arange(degree + 1)
    B = np.cos(np.outer(th, n))
    D = -n * np.sin(np.outer(th, n))
    f1, g1 = _model_rates(problem, th)
    A2 = _input_rows(B, D)
    r = problem.k / problem.gamma
    memo: dict = {}

    def beta(log_lam):
        if log_lam not in memo:
            memo[log_lam] = _solve_lp(B, D, A2, f1, g1, math.exp(log_lam))
        return memo[log_lam][0]

    lo, hi = math.log(LAM_FLOOR * min(1.0, r * r)), 0.0
    scan = np.linspace(lo, hi, _SCAN)
    i = int(np.argmin([beta(L) for L in scan]))
    if not math.isfinite(memo[scan[i]][0]):
        return None
    a, b = scan[max(i - 1, 0)], scan[min(i + 1, _SCAN - 1)]
    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(_GOLDEN_STEPS):
        c, d = b - g * (b - a), a + g * (b - a)
        if beta(c) < beta(d):
            b = d
        else:
            a = c
    best = min(memo, key=lambda L: memo[L][0])
    beta_u, coef = memo[best]
    # cos(n dphi) = T_n(c): the monomials of p in c, as the checker reads them
    mono = chebyshev.cheb2poly(coef)
    p = tuple(((0, j), float(cj)) for j, cj in enumerate(mono) if cj != 0.0)
    lam_u = math.exp(best)
    # back from gamma units: rate lam = gamma lam_u, and rho p <= beta_u / gamma (W = 1)
    return RhoPCertificate(problem.k, problem.gamma, problem.feedforward, p,
                           problem.gamma * lam_u, beta_u / problem.gamma)


def certify_cosine_lp(problem: TrackingProblem):
    """(certificate, proof, timings): the first proposal of :data:`ATTEMPTS` that
    :func:`~cno_analysis.certify.verify.prove` proves for ``problem.unit()``, else the last
    proposal and its failed proof (or None, None when no LP was feasible)."""
    unit = problem.unit()

    def build(degree, grid):
        return build_cosine_lp(unit, degree=degree, grid=grid)

    return first_proved(ATTEMPTS, build, lambda cert: prove(unit, cert),
                        lambda degree, grid: f"{degree},{grid}")
