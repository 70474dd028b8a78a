"""Was ``scenario.dt`` inside RK4's stability interval for the swarm it simulated? (eq. 4, 10)

This diagnostic uses the analyses (:mod:`cno_analysis.formation.equilibrium` for Phi's Hessian,
:mod:`cno_analysis.closed_loop` for RK4's stability interval), so it lives beside them and not
in :mod:`cno_analysis.simulate`, which stays an independent witness of those analyses (it
imports only the model). The commands that report it (``simulate``, ``check``'s scenario run,
``report``) call :func:`attach` on the simulator's result.

Fixed-step RK4 integrates x' = -a x stably iff a dt <= 2.7853
(:data:`cno_analysis.closed_loop.RK4_REAL_STABILITY`). Near the formation a run ends in, the
stiffest rate a depends on how the robots move there:

- **moving reference** (|dP_r/dt| > 0 at the end): with the headings aligned to the errors,
  the positions obey Q' = -gamma alpha1 H Q, H the Hessian of Phi (proofs/formation.md s. 7),
  so a = gamma alpha1 lambda_max(H) (tests/test_closed_loop.py: a perturbed formation settles at
  0.9 times the limit and not at 1.1);
- **static reference**: the robots come to rest on straight lines with their headings held, so
  a robot moves only along its heading h_i, Q' = -gamma alpha1 Pi H Q with Pi = diag(h_i h_i^T),
  and a = gamma alpha1 lambda_max(Pi H Pi) (smaller; tests/test_simulate_step_stability.py: the
  Fig. 5 set settles at dt = 0.02, 1.8 times the moving limit, and stops settling just past
  this one). It depends on the final headings, so it is an estimate, not a sharp limit.

With exact feed-forward the heading errors obey dphi' = -k dphi (proofs/tracking.md s. 3), a
third rate a = k. Past a limit the simulated swarm near its equilibrium is a numerical artefact
(errors stop converging or blow up), whatever the controller does, so ``simulate`` reports the
limits at the final configuration and warns when ``dt`` exceeds them. The Hessian is Phi's at
the final positions with the pairs sensed there (a leader, if any, is treated like the others;
obstacle terms are left out).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..closed_loop import RK4_REAL_STABILITY, rk4_limit

__all__ = ["DENSE_MAX", "stiffness_matrix", "largest_eigenvalue", "gershgorin_bound",
           "step_stability", "attach"]

#: Up to this many unknowns the spectrum is computed densely; above, a Gershgorin bound first
#: and ARPACK's Lanczos only when the bound cannot settle the question.
DENSE_MAX = 400


def stiffness_matrix(P, potential, alpha1: float, reference, headings=None):
    """The Hessian H of Phi at positions ``P`` (N, 2); with ``headings`` (N,) the (N, N) matrix
    S = V^T H V, V = diag(h_i) the unit headings, whose spectrum is the nonzero one of
    Pi H Pi (Pi = V V^T: each robot moves only along its heading). Dense up to
    :data:`DENSE_MAX` unknowns, else scipy.sparse csr."""
    import scipy.sparse as spa

    from ..formation.equilibrium import phi_terms

    P = np.asarray(P, dtype=float)
    n = P.shape[0]
    unknowns = n if headings is not None else 2 * n
    sparse = unknowns > DENSE_MAX
    H = phi_terms(P, potential, alpha1, reference, sparse=sparse).hessian
    H = spa.csr_matrix(H) if sparse else (H.toarray() if spa.issparse(H) else np.asarray(H))
    if headings is None:
        return H
    h = np.column_stack([np.cos(headings), np.sin(headings)])
    V = spa.csr_matrix((h.ravel(), (np.arange(2 * n), np.repeat(np.arange(n), 2))),
                       shape=(2 * n, n))
    S = V.T @ H @ V
    return spa.csr_matrix(S) if sparse else np.asarray(S)


def gershgorin_bound(M) -> float:
    """max_i sum_j |M_ij| >= lambda_max(M) for a symmetric M (Gershgorin's circles)."""
    return float(np.max(np.asarray(abs(M).sum(axis=1)).ravel()))


def largest_eigenvalue(P, potential, alpha1: float, reference, headings=None) -> float:
    """lambda_max of :func:`stiffness_matrix` (dense eigvalsh, or Lanczos when sparse)."""
    return _largest(stiffness_matrix(P, potential, alpha1, reference, headings))


def _largest(M) -> float:
    import scipy.sparse as spa

    if not spa.issparse(M):
        return float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
    from scipy.sparse.linalg import eigsh

    return float(eigsh(M, k=1, which="LA", return_eigenvectors=False, tol=1e-8)[0])


def step_stability(params, q_final, reference_point, reference_velocity
                   ) -> tuple[dict, list[str]]:
    """The RK4 step limits at the final configuration and the warnings for ``scenario.dt``.

    Returns ``(info, warnings)``; ``info`` holds ``dt``, ``regime`` ("moving" or "static"
    reference), ``lambda_max`` (of H, or of Pi H Pi when static; ``None`` when a large swarm's
    Gershgorin bound already settles the question), ``lambda_max_bound`` (that bound),
    ``stiffest_rate`` (gamma alpha1 times lambda_max, else the bound), ``rk4_dt_limit``
    (2.7853 / stiffest_rate: exact, or from the bound a safe lower limit; ``limit_kind`` says
    which; None for one robot), ``heading_dt_limit`` (2.7853 / k, exact feed-forward only) and
    ``within_limits``.
    """
    import scipy.sparse as spa
    from scipy.sparse.linalg import ArpackError

    dt = float(params.scenario.dt)
    q = np.asarray(q_final, dtype=float)
    moving = bool(np.hypot(*np.asarray(reference_velocity, dtype=float)[:2]) > 0)
    lam = bound = None
    kind = None
    trouble = ""
    if q.shape[0] >= 2:
        M = stiffness_matrix(q[:, :2], params.potential, params.formation.alpha1,
                             reference_point, None if moving else q[:, 2])
        bound = gershgorin_bound(M)
        kind = "exact"
        try:
            if not math.isfinite(bound):   # parameters at the ends of the float range
                raise ValueError("Phi's Hessian there is not finite")
            if spa.issparse(M):
                safe = rk4_limit(params, bound)["rk4_dt_limit"]
                if safe is not None and dt <= safe:
                    kind = "bound"   # Lanczos on 1e5 robots costs seconds, cannot change this
                else:
                    lam = _largest(M)
            else:
                lam = _largest(M)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError, ArpackError) as exc:
            lam = bound = kind = None
            trouble = str(exc) or type(exc).__name__
    exact = params.tracking.feedforward == "exact"
    info = {"dt": dt, "regime": "moving" if moving else "static",
            **rk4_limit(params, lam if kind == "exact" else bound),
            "lambda_max_bound": bound, "limit_kind": kind,
            "heading_dt_limit": RK4_REAL_STABILITY / params.tracking.k if exact else None}
    info["lambda_max"] = lam
    # a limit past the float range (k = 1e-310: 2.785 / k = inf) is no limit: null, not inf
    for key, value in info.items():
        if isinstance(value, float) and not math.isfinite(value):
            info[key] = None
    warnings = []
    if trouble:
        warnings.append(f"the RK4 step limit of the formation at the final configuration could "
                        f"not be computed ({trouble}); scenario.dt = {dt:g} is not checked "
                        "against it")
    if info["rk4_dt_limit"] is not None and dt > info["rk4_dt_limit"]:
        mode = ("gamma alpha1 lambda_max(H)" if moving else
                "gamma alpha1 lambda_max(Pi H Pi), headings held at rest")
        warnings.append(
            f"scenario.dt = {dt:g} exceeds the RK4 stability limit {info['rk4_dt_limit']:.4g} of "
            f"the formation's stiffest mode at the final configuration ({mode} = "
            f"{info['stiffest_rate']:.4g}): the simulated formation may not settle near its "
            f"equilibrium; use dt < {info['rk4_dt_limit']:.4g}")
    if info["heading_dt_limit"] is not None and dt > info["heading_dt_limit"]:
        warnings.append(
            f"scenario.dt = {dt:g} exceeds the RK4 stability limit "
            f"{info['heading_dt_limit']:.4g} = 2.785/k of the heading mode dphi' = -k dphi; "
            f"use dt < {info['heading_dt_limit']:.4g}")
    info["within_limits"] = not warnings
    return info, warnings


def attach(result) -> dict | None:
    """Run :func:`step_stability` on a :class:`~cno_analysis.simulate.SimulationResult`'s final
    frame and store it in the result: ``summary["step_stability"]`` (None when the final state
    is not finite), its warnings appended to ``result.warnings`` (once, however often this is
    called) and its time charged to ``output_time_s`` and ``wall_time_s``.

    Returns the ``step_stability`` object.
    """
    from ..simulate.result import add_output_time

    if result.summary.get("step_stability") is not None:  # attached already
        return result.summary["step_stability"]
    t0 = time.perf_counter()
    q = np.asarray(result.state[-1], dtype=float) if len(result.state) else np.zeros((0, 3))
    info = None
    if q.size and np.all(np.isfinite(q)):
        ref = np.asarray(result.final_reference, dtype=float)
        info, warnings = step_stability(result.params, q, ref[:2], ref[2:4])
        # the simulator's own warnings (a duration that is not a whole number of steps) stay
        # after the step limits, as before the diagnostic moved out of the simulator
        result.warnings[:0] = warnings
    result.summary["step_stability"] = info
    add_output_time(result.summary, time.perf_counter() - t0)
    return info
