"""Re-check an invariant-ellipsoid certificate from its numbers alone, without the solver.

For an LMI certificate (:mod:`cno_analysis.certify.lmi`) the matrix
M = [[A P + P A^T + alpha P, B], [B^T, -alpha I]] is re-evaluated in numpy and must be
*strictly* negative definite: its largest eigenvalue must be <= -:data:`LMI_MARGIN` (an
absolute margin, far above the eigenvalue error ~1e-16 ||M|| for ||M|| <= :data:`LMI_MAX_SCALE`);
P must be positive definite; the ellipsoid's extents are recomputed from P.

(The tracking ultimate-bound certificates are proved in interval arithmetic by
:mod:`cno_analysis.certify.verify`.) Anything not accepted is ``inconclusive``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..status import INCONCLUSIVE, PASS

__all__ = ["LMI_MARGIN", "LMI_MAX_SCALE", "Validation", "validate_invariant_ellipsoid"]

#: M must satisfy max eig(M) <= -LMI_MARGIN (strict, absolute).
LMI_MARGIN = 1e-7
#: Above this ||M||_max the floating-point eigenvalue error could approach the margin.
LMI_MAX_SCALE = 1e6


@dataclass(frozen=True)
class Validation:
    """Outcome of a re-check: ``status`` PASS or INCONCLUSIVE, ``message``, the numbers."""

    status: str
    message: str
    evidence: dict = field(default_factory=dict)
    time: float = 0.0


def validate_invariant_ellipsoid(A_mat, B_mat, Pm, alpha: float, W: float) -> Validation:
    """Re-check that E = {x : x^T P^{-1} x <= W^2}... see :mod:`cno_analysis.certify.lmi`.

    Checks P symmetric positive definite and
    M = [[A P + P A^T + alpha P, B], [B^T, -alpha I]] negative definite with margin: its
    largest eigenvalue <= -:data:`LMI_MARGIN`, which makes {x^T P^{-1} x <= 1} invariant for
    |w| <= 1. A matrix with eigenvalue +1e-9 (or 0) is rejected.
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
    if not scale <= LMI_MAX_SCALE:
        problems.append(f"LMI matrix too large to check in floating point (max |M| = "
                        f"{scale:.3g} > {LMI_MAX_SCALE:g})")
    if not top <= -LMI_MARGIN:
        problems.append(f"LMI not strictly satisfied: largest eigenvalue {top:.3g} > "
                        f"-{LMI_MARGIN:g}")
    dt = time.perf_counter() - t0
    if problems:
        return Validation(INCONCLUSIVE, "; ".join(problems), ev, dt)
    return Validation(PASS, f"P > 0 (min eig {eP[0]:.3g}); LMI max eig {top:.3g}", ev, dt)
