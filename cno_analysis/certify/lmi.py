"""Smallest invariant ellipsoid of a linear system x' = A x + B w, |w| <= 1 (an LMI in cvxpy).

E(P) = {x : x^T P^{-1} x <= 1} is invariant (and attracts every trajectory) when, for some
alpha > 0 (proofs/tracking.md, "LMI"),

    [[A P + P A^T + alpha P, B], [B^T, -alpha I]]  <  0,     P > 0

(with V = x^T P^{-1} x: V' <= -alpha V + alpha |w|^2 by the Schur complement). For fixed alpha
this is an LMI in P; the extent of E along an output row c is sqrt(c P c^T), minimised here;
alpha is chosen by a golden-section search on (0, 2 min(-Re eig A)). The result is re-checked
by :func:`cno_analysis.certify.validate.validate_invariant_ellipsoid`; a solver status other
than optimal or a failed re-check gives ``inconclusive``.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..status import INCONCLUSIVE, PASS
from .golden import golden_section

#: The program asks max eig(M) <= -_PROGRAM_MARGIN; the re-check accepts <= -LMI_MARGIN (1e-7).
_PROGRAM_MARGIN = 1e-6

__all__ = ["EllipsoidResult", "solve_ellipsoid", "smallest_invariant_ellipsoid",
           "revalidate_ellipsoid"]


@dataclass
class EllipsoidResult:
    """``status`` (pass only after validation), ``extent`` = sqrt(c P c^T) along the output,
    ``P``, ``alpha``, ``solver_status``, ``message``, ``validation``, ``time``."""

    status: str
    solver_status: str
    message: str
    extent: float | None
    P: np.ndarray | None
    alpha: float | None
    validation: object = None
    time: float = 0.0
    evidence: dict = field(default_factory=dict)


def _ellipsoid_problem(A, B, c):
    """The LMI of the module docstring with alpha as a cvxpy Parameter (DPP: alpha P is
    parameter times variable), so the golden-section search re-solves without rebuilding."""
    import cvxpy as cp

    n, m = B.shape
    Pv = cp.Variable((n, n), symmetric=True, name="P")
    alpha = cp.Parameter(nonneg=True, name="alpha")
    M = cp.bmat([[A @ Pv + Pv @ A.T + alpha * Pv, B], [B.T, -alpha * np.eye(m)]])
    # strictly negative with 10x the margin the re-check demands (validate.LMI_MARGIN)
    cons = [Pv >> 1e-9 * np.eye(n), 0.5 * (M + M.T) << -_PROGRAM_MARGIN * np.eye(n + m)]
    prob = cp.Problem(cp.Minimize(cp.trace(c @ Pv @ c.T) + 1e-9 * cp.trace(Pv)), cons)
    return prob, Pv, alpha


def solve_ellipsoid(A, B, c, alpha: float, solver: str = "CLARABEL", _problem=None):
    """One LMI solve at fixed alpha: minimise c P c^T. Returns (status, P or None)."""
    import cvxpy as cp

    A, B, c = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, c))
    prob, Pv, alpha_par = _problem if _problem is not None else _ellipsoid_problem(A, B, c)
    alpha_par.value = float(alpha)
    try:
        with warnings.catch_warnings():
            # "Solution may be inaccurate": the status (optimal_inaccurate) says it, and only
            # an optimal P is used
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        return f"solver_error: {exc}", None
    if prob.status != "optimal" or Pv.value is None:
        return prob.status, None
    return prob.status, np.asarray(Pv.value)


def smallest_invariant_ellipsoid(A, B, c, n_alpha: int = 9) -> EllipsoidResult:
    """Smallest extent along ``c`` of an invariant ellipsoid of x' = A x + B w, |w| <= 1.

    Examples
    --------
    >>> r = smallest_invariant_ellipsoid([[-5.0]], [[1.0]], [[1.0]])   # rho' = -5 rho + w
    >>> r.status, round(r.extent, 4)                                     # 1 / 5
    ('pass', 0.2)
    """
    from .validate import validate_invariant_ellipsoid

    t0 = time.perf_counter()
    A = np.atleast_2d(np.asarray(A, dtype=float))
    eig = np.linalg.eigvals(A)
    if not np.all(eig.real < 0):
        # no invariant ellipsoid exists; still ask the solver (it must say infeasible)
        status, P = solve_ellipsoid(A, B, c, 1.0)
        return EllipsoidResult(INCONCLUSIVE, status,
                               f"A is not Hurwitz (max Re eig {eig.real.max():.3g}); "
                               f"solver status {status!r}", None, None, None,
                               time=time.perf_counter() - t0)
    top = 2.0 * float(np.min(-eig.real))
    cache: dict = {}
    Bm, cm = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (B, c))
    problem = _ellipsoid_problem(A, Bm, cm)

    def f(al):
        if al not in cache:
            cache[al] = solve_ellipsoid(A, Bm, cm, al, _problem=problem)
        st, P = cache[al]
        cc = np.atleast_2d(np.asarray(c, dtype=float))
        return math.inf if P is None else float((cc @ P @ cc.T)[0, 0])

    golden_section(f, 1e-3 * top, top * (1 - 1e-3), n_alpha)
    al = min(cache, key=f)
    st, P = cache[al]
    if P is None:
        return EllipsoidResult(INCONCLUSIVE, st, f"no alpha gave an optimal LMI solution "
                               f"(last status {st!r})", None, None, None,
                               time=time.perf_counter() - t0)
    return revalidate_ellipsoid(A, B, c, P, al, st, t0=t0)


def revalidate_ellipsoid(A, B, c, P, alpha: float, solver_status: str = "optimal", *,
                         t0: float | None = None) -> EllipsoidResult:
    """The :class:`EllipsoidResult` of a proposed (P, alpha), ``pass`` only if
    :func:`~cno_analysis.certify.validate.validate_invariant_ellipsoid` accepts it. Used on new
    solver answers and on proposals read back from :mod:`cno_analysis.certify.store` alike."""
    from .validate import validate_invariant_ellipsoid

    t0 = time.perf_counter() if t0 is None else t0
    A, B, P = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, P))
    v = validate_invariant_ellipsoid(A, B, P, alpha, 1.0)
    cc = np.atleast_2d(np.asarray(c, dtype=float))
    extent = float(np.sqrt(max(float((cc @ (0.5 * (P + P.T)) @ cc.T)[0, 0]), 0.0)))
    status = PASS if v.status == PASS else INCONCLUSIVE
    return EllipsoidResult(status, solver_status, v.message, extent if status == PASS else None,
                           P, alpha, v, time.perf_counter() - t0)
