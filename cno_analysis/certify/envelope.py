"""Builder of the envelope certificate for exact feed-forward (``proofs/tracking.md`` s. 2).

With exact feed-forward dphi' = -k dphi, and a target with |u| <= W can still force rho = 0
(running at the robot) and pass through it, after which dphi restarts near pi. The set
{rho <= W f(dphi)} is invariant and attracting when (E1) gamma cos^2(dphi) f - k dphi f' > 1
(checker: :mod:`cno_analysis.certify.verify`). This module finds such an f: an even Chebyshev
series f = sum_n a_n T_2n(dphi / pi), by a linear program on Chebyshev nodes of [0, pi] (HiGHS through
:func:`scipy.optimize.linprog`) that minimises max f with E1 >= 1 + margin; the grid answer is
only a proposal, :func:`~cno_analysis.certify.verify.prove` decides. The smallest possible
d is the exact pass-through worst case (:func:`cno_analysis.tracking.bounds.passthrough_worst_case`,
computed without any Lyapunov function); the LP comes within ~1-3 % of it for k / gamma >= 0.01
and, with the higher degrees of :data:`ATTEMPTS`, within 2-7 % down to k / gamma = 6e-4.
"""

from __future__ import annotations

import math

import numpy as np

from .attempts import first_proved
from .problem import TrackingProblem
from .verify import EnvelopeCertificate, TrackingProof, prove

__all__ = ["DEGREE", "MARGIN", "AIM", "build_envelope", "certify_envelope"]

#: Number of Chebyshev terms beyond the constant (f has degree 2 DEGREE in dphi).
DEGREE = 16
#: Relative slack demanded on the grid so that E1 stays > 0 between grid points and in balls.
MARGIN = 5e-3
_GRID = 2001
#: (degree, margin) tried in turn. The first suits most k / gamma; at k / gamma ~ 1e-3 the
#: optimal envelope has a sharp shoulder that degree 16 fits only 13-22 % above the exact worst
#: case, degree 24-32 within 2-10 %, but a degree-32 series needs a larger margin to be proved.
ATTEMPTS = ((DEGREE, MARGIN), (24, 2 * MARGIN), (2 * DEGREE, MARGIN), (2 * DEGREE, 2 * MARGIN),
            (2 * DEGREE, 4 * MARGIN), (2 * DEGREE, 8 * MARGIN))
#: With a target (the exact worst case), a proved d within this much of it ends the search
#: (clear of tracking.analytic's 10 %).
AIM = 0.075


def _basis(theta: np.ndarray, n_terms: int):
    """T_2n(theta/pi) and its theta-derivative, n = 0..n_terms, by the psi substitution
    theta = pi cos psi: T_2n = cos(2 n psi), d/dtheta T_2n = 2n sin(2 n psi) / (pi sin psi)."""
    psi = np.arccos(np.clip(theta / math.pi, -1.0, 1.0))
    n = np.arange(n_terms + 1)
    B = np.cos(np.outer(psi, 2 * n))
    with np.errstate(invalid="ignore", divide="ignore"):
        D = (2 * n) * np.sin(np.outer(psi, 2 * n)) / (math.pi * np.sin(psi)[:, None])
    # at psi = 0 (theta = pi) the limit is 2n * 2n / pi
    D[psi < 1e-12] = (2 * n) ** 2 / math.pi
    return B, D


def build_envelope(problem: TrackingProblem, *, degree: int = DEGREE, margin: float = MARGIN,
                   grid: int = _GRID) -> EnvelopeCertificate | None:
    """Solve the grid LP for ``problem`` at W = 1; None when the LP has no solution."""
    from scipy.optimize import linprog

    # units of W / gamma, columns scaled so F's O(1/r) variation clears the LP's tolerance
    r = problem.k / problem.gamma
    col = np.ones(degree + 1)
    col[1:] = 1.0 / max(r, 1.0)
    # Chebyshev nodes: uniform in psi (dphi = pi cos psi), dense near dphi = pi where the
    # series varies fastest in dphi
    th = math.pi * np.cos(np.linspace(0.0, math.pi / 2, grid))
    B, D = _basis(th, degree)
    B, D = B * col, D * col
    E1 = np.cos(th)[:, None] ** 2 * B - r * th[:, None] * D
    m, n = B.shape
    floor = 0.05
    zeros = np.zeros((m, 1))
    A_ub = np.vstack([np.hstack([-E1, zeros]), np.hstack([-B, zeros]),
                      np.hstack([B, -np.ones((m, 1))])])
    b_ub = np.concatenate([-(1 + margin) * np.ones(m), -floor * np.ones(m), np.zeros(m)])
    c = np.zeros(n + 1)
    c[-1] = 1.0
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * (n + 1), method="highs")
    if res.status != 0:
        return None
    a = tuple(float(x) for x in res.x[:-1] * col / problem.gamma)
    d = float(res.x[-1]) * (1 + margin) / problem.gamma
    return EnvelopeCertificate(problem.k, problem.gamma, problem.feedforward, a, d)


def certify_envelope(problem: TrackingProblem, target: float | None = None
                     ) -> tuple[EnvelopeCertificate | None, TrackingProof | None, dict]:
    """Build and prove, trying :data:`ATTEMPTS` in turn. Without ``target`` the first proved
    certificate is returned; with ``target`` (the exact worst-case unit bound, which no
    certificate can beat) the first proved within :data:`AIM` of it, else the smallest proved
    d. Returns the certificate, its proof (against the unit problem scaled to ``problem.W``)
    and timings; the last attempt's when none is proved."""

    def build(degree, margin):
        return build_envelope(problem, degree=degree, margin=margin)

    def close_enough(cert):
        return target is None or cert.d_unit <= target * (1 + AIM)

    return first_proved(ATTEMPTS, build, lambda cert: prove(problem, cert),
                        lambda degree, margin: f"{degree},{margin:g}",
                        better=lambda new, old: new.d_unit < old.d_unit, enough=close_enough)
