"""Local minimisation of Phi (:mod:`.phi`): from one start to one rest point of (eq. 10).

:func:`minimize_phi` validates its input once and runs the stages, each a function here with
its own stop reason: a descent on Phi_c with its kinks rounded off (:func:`_smoothed_descent`),
L-BFGS then shifted Newton (:func:`_hybrid_descent`, kernels in :mod:`.descent`), early
cut-off solves at a kink (:func:`_kink_attempts`), the smooth active set on the frozen sensed
pairs (:func:`_active_set`), and the hand-off to the cut-off rest point (:func:`_hand_off`,
:mod:`.cutoff`). The residual ||grad Phi||_inf is returned as evidence and decides convergence;
no stage runs to an iteration limit: a stalled residual, a revisited sensed set or the
:class:`~.budget.Budget` stop it. scipy's trust-region methods remain available (``method=``).
The stages and their calibration: docs/formation_solver.md.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
import scipy.optimize as so
import scipy.sparse as sp

from ..params import PotentialParams, require_section
from .. import _blas
from .phi import (CONVERGED, GRAD_RTOL, NOT_CONVERGED, candidate_pairs, evaluate_phi,
                  resolve_backend, sensed_pairs, within_tolerance)
from . import cutoff as cfm
from .budget import Budget
from .descent import (DESCENT_MAX_ITER, DESCENT_RTOL, NeighbourList, descend, newton,
                      newton_polish, round_kinks)
from .spectrum import DENSE_FACTOR_MAX

__all__ = ["METHODS", "LocalMinimum", "minimize_phi", "reference_spacing"]

#: The trust region is asked for this fraction of the tolerance: soft modes need it, a polish ends.
TRUST_GTOL_FACTOR = 0.1
#: Rounds of "freeze the sensed pairs, polish, re-sense" before giving up on consistency.
MAX_ACTIVE_SET_ROUNDS = 8
#: Above this number of unknowns the minimiser uses trust-krylov (Hessian-vector products).
DENSE_SOLVER_MAX = 1200
#: Solvers of :func:`minimize_phi` (the first is the default).
METHODS = ("newton", "trust-krylov", "trust-exact")
#: Half-width of the rounded kinks of the warm-start descent, in units of s_d.
SMOOTH_RTOL = 0.01
#: The rounding is tightened in these steps (units of s_d) when the first contact set fails.
SMOOTH_LEVELS = (SMOOTH_RTOL, 1e-3)
#: L-BFGS iterations per early try on the kinked Phi_c after the rounded descent: it creeps there.
KINK_MAX_ITER = 300
#: Cut-off solves per local solve: each is costly with a jammed band.
MAX_CUTOFF_SOLVES = 4
#: Early cut-off solves tried during the descent before it runs on without the kink stop.
KINK_ATTEMPTS = 3
#: Skin of the L-BFGS stage's neighbour list, in units of s_d (:class:`~.descent.NeighbourList`).
NEIGHBOUR_SKIN = 0.1
#: L-BFGS / Newton alternations; Newton hands back after steps with shift > NEWTON_BAIL_TAU h.
HYBRID_ROUNDS = 4
NEWTON_BAIL_TAU = 1e-3
#: Largest displacement of one robot in one Newton step, in units of the pair spacing r*.
NEWTON_STEP_CAP = 1.0


def reference_spacing(potential) -> float:
    """r* (Theorem 1) when it exists, else sqrt(min(l_a, l_r)): the length scale of steps."""
    from ..pair import closed_form_spacing

    r = closed_form_spacing(potential)
    return r if r is not None else math.sqrt(min(potential.l_a, potential.l_r))


@dataclass(frozen=True)
class LocalMinimum:
    """Outcome of one local minimisation of Phi.

    ``status`` is :data:`CONVERGED` when ||grad Phi||_inf <= ``tolerance`` at the returned
    point, else :data:`NOT_CONVERGED` (the point is then not an equilibrium and must not be used
    as one). ``residual`` is ||grad Phi||_inf there, recomputed after the solver returned;
    ``tolerance`` = GRAD_RTOL * force_scale (see :class:`PhiTerms`).
    """

    status: str
    message: str
    positions: np.ndarray
    phi: float
    residual: float
    iterations: int
    evaluations: int
    method: str
    wall_time_s: float
    tolerance: float = 0.0
    #: "interior" (no pair on the cut-off: grad Phi = 0) or "on-cutoff" (pairs at |d| = s_d,
    #: a Clarke-stationary point of Phi_c found by :func:`~.cutoff.solve_on_cutoff`).
    kind: str = "interior"
    #: The cut-off solve behind an "on-cutoff" point (contacts, multipliers, reduced spectrum).
    cutoff: object = None
    #: Phi_c, the continuous energy (:func:`~.phi.cutoff_shift`); it ranks minima.
    phi_continuous: float = math.nan

    @property
    def success(self) -> bool:
        return self.status == CONVERGED


@_blas.limited()
def minimize_phi(P0: ArrayLike, potential: PotentialParams, alpha1: float = math.inf,
                 reference: ArrayLike = (0.0, 0.0), *,
                 rtol: float = GRAD_RTOL, max_iter: int = 500,
                 method: str | None = None, backend: str | None = None,
                 budget: Budget | None = None) -> LocalMinimum:
    """Local minimum of Phi from ``P0`` by Newton's method on the exact Hessian.

    Parameters
    ----------
    P0 : array_like, shape (N, 2)
        Start.
    potential, alpha1, reference
        As in :func:`phi_terms`.
    rtol : float
        Required ||grad Phi||_inf relative to the force scale (default :data:`GRAD_RTOL`).
    max_iter : int
        Iteration cap of each stage.
    method : {"newton", "trust-krylov", "trust-exact"} or None
        ``None`` is "newton": a line-search Newton method on the exact (sparse or dense)
        Hessian, made positive definite by the smallest shift tau I that lets a Cholesky
        factorisation (dense LAPACK, or sparse LU with diagonal pivots) succeed; see
        :func:`~.descent.newton`. "trust-krylov" / "trust-exact" are scipy's trust-region methods
        followed by a Levenberg-Marquardt polish (the earlier solver, kept for comparison:
        :file:`benchmarks/bench_equilibrium_n1000.py`).
    backend : {"compiled", "casadi"} or None
        Pair terms, see :func:`phi_terms`.
    budget : Budget, optional
        Wall-clock limit; when it runs out the result is NOT_CONVERGED with the reason.

    Returns
    -------
    LocalMinimum
        ``status``, ``positions``, ``phi``, the ``residual`` ||grad Phi||_inf and its
        ``tolerance``, ``kind`` (interior or on the cut-off).

    Raises
    ------
    ValueError
        ``P0`` is not of shape (N, 2), or ``method`` is unknown.
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> m = minimize_phi([[-0.3, 0.0], [0.3, 0.0]], DEFAULT.potential, alpha1=0.5)
    >>> m.status, round(float(np.linalg.norm(m.positions[0] - m.positions[1])), 6)   # = n2_spacing(.., 0.5)
    ('converged', 0.450292)
    """
    require_section(potential, "potential")
    t0 = time.perf_counter()
    P0 = np.asarray(P0, dtype=float)
    if P0.ndim != 2 or P0.shape[1] != 2:
        raise ValueError(f"`P0` must have shape (N, 2), got {P0.shape}")
    if method is None:
        method = "newton"
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}, got {method!r}")
    backend = resolve_backend(backend)
    n = P0.shape[0]
    if n < 2 and math.isinf(alpha1):
        t = evaluate_phi(P0, potential, alpha1, reference, hessian=False, backend=backend)
        return LocalMinimum(CONVERGED, "a single robot without pull is at rest anywhere",
                            P0.copy(), t.value, float(np.max(np.abs(t.gradient), initial=0.0)),
                            0, 1, "none", time.perf_counter() - t0, t.tolerance(rtol))
    if method == "newton":
        methods = ["newton"]
    else:
        methods = [method] + (["trust-exact"] if method != "trust-exact"
                              and 2 * n <= DENSE_SOLVER_MAX else [])
    ctx = _Solve(n, potential, alpha1, reference, rtol, max_iter, backend, budget, t0)
    return _run_methods(ctx, P0.ravel().copy(), methods, method)


def _run_methods(ctx: _Solve, x, methods, method) -> LocalMinimum:
    """Stage 1, the active set and the cut-off hand-off for each method in turn.

    Stops (its stop reason): a cut-off rest point found (returned), a consistent active set
    within the tolerance, or the last method. Assumes valid input.
    """
    for meth in methods:
        x, found = _first_stage(ctx, x, meth)
        if found is not None:
            return found
        act = _active_set(ctx, x, meth)
        x = act.x
        t = ctx.terms(x)
        if act.consistent and within_tolerance(float(np.max(np.abs(t.gradient))),
                                               t.tolerance(ctx.rtol)):
            method = meth
            break
        if ctx.cut and not act.consistent and not ctx.expired():
            found = _hand_off(ctx, x)
            if found is not None:
                return found
    return _result(ctx, x, method, act)


@dataclass
class _Solve:
    """The state one local solve shares across its stages: the problem (validated by
    :func:`minimize_phi`), the evaluation count, the iterations and the cut-off solves' reasons."""

    n: int
    potential: PotentialParams
    alpha1: float
    reference: ArrayLike
    rtol: float
    max_iter: int
    backend: str
    budget: Budget | None
    t0: float
    count: int = 0
    iterations: int = 0
    cut_why: list = field(default_factory=list)

    def __post_init__(self):
        # the Newton systems are factored densely up to DENSE_FACTOR_MAX unknowns: assemble so
        self.fmt = False if 2 * self.n <= DENSE_FACTOR_MAX else None
        self.step_cap = NEWTON_STEP_CAP * reference_spacing(self.potential)
        self.s_d = self.potential.sensing_distance
        self.cut = math.isfinite(self.s_d) and self.n >= 2
        self.jump = cfm.contact_jump(self.potential) if self.cut else math.nan

    def expired(self, z=None) -> bool:
        """The budget ran out (``z`` unused: the signature of a descent's ``stop``)."""
        return self.budget is not None and self.budget.expired()

    def terms(self, x, pairs=None):
        """Phi and its gradient at ``x`` (uncounted: the judgement of a stage's end point)."""
        return evaluate_phi(x.reshape(self.n, 2), self.potential, self.alpha1, self.reference,
                            hessian=False, pairs=pairs, backend=self.backend)

    def count_eval(self, z, nl):
        self.count += 1
        P = z.reshape(self.n, 2)
        return evaluate_phi(P, self.potential, self.alpha1, self.reference, hessian=False,
                            backend=self.backend, candidates=nl(P) if nl is not None else None)

    def smoothed_eval(self, z, nl, delta):
        """Phi_c with each pair's kink at s_d rounded off over |r - s_d| < delta (a warm start
        only: see :func:`~.descent.round_kinks`)."""
        t = self.count_eval(z, nl)
        P = z.reshape(self.n, 2)
        ci, cj = nl(P) if nl is not None else candidate_pairs(P, self.s_d + delta, sort=False)
        return round_kinks(t, P, ci, cj, self.s_d, self.jump, delta)

    def evaluate(self, z, pairs, hessian=True):
        self.count += 1
        return evaluate_phi(z.reshape(self.n, 2), self.potential, self.alpha1, self.reference,
                            hessian=hessian, pairs=pairs, backend=self.backend, sparse=self.fmt)

    def stop_at_cutoff(self, z):
        """A cut-off pair or the budget ends L-BFGS restarts: they do not help at a kink."""
        return ((self.cut and bool(cfm.near_contact_pairs(z.reshape(self.n, 2), self.s_d)))
                or (self.budget is not None and self.budget.expired()))

    def trust_region(self, x, pairs, meth):
        """scipy's trust-region ``meth`` on the branch of Phi with ``pairs`` (None: sensed)."""
        cache: dict = {}

        def terms(z):
            key = z.tobytes()
            if cache.get("key") != key:
                self.count += 1
                cache["key"] = key
                cache["t"] = evaluate_phi(z.reshape(self.n, 2), self.potential, self.alpha1,
                                          self.reference, pairs=pairs, backend=self.backend)
            return cache["t"]

        def dense_hessian(z):
            H = terms(z).hessian
            return H.toarray() if sp.issparse(H) else H

        second = ({"hess": dense_hessian} if meth == "trust-exact" else
                  {"hessp": lambda z, p: terms(z).hessian @ p})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the status is judged below from the residual
            return so.minimize(lambda z: terms(z).continuous_value, x,
                               jac=lambda z: terms(z).gradient, method=meth, **second,
                               options={"gtol": TRUST_GTOL_FACTOR * terms(x).tolerance(self.rtol),
                                        "maxiter": self.max_iter})

    def on_cutoff(self, z, contacts, resting_only=False):
        """The cut-off rest point near z as a LocalMinimum, or None (reason kept in ``cut_why``)."""
        if len(self.cut_why) >= MAX_CUTOFF_SOLVES:
            return None
        sol = cfm.solve_on_cutoff(z.reshape(self.n, 2), self.potential, self.alpha1,
                                  self.reference, contacts=contacts, rtol=self.rtol,
                                  budget=self.budget, backend=self.backend,
                                  inequality_fallback=not self.cut_why)
        if not sol.success:
            self.cut_why.append(sol.message)
            return None
        if resting_only and sol.stability()[0] not in ("strict_minimum", "degenerate"):
            self.cut_why.append(f"the cut-off rest point found is a {sol.stability()[0]}")
            return None
        # a pair at |d| = s_d is not sensed (strict <), whichever side rounding left it on
        fin = evaluate_phi(sol.positions, self.potential, self.alpha1, self.reference,
                           hessian=False, pairs=cfm.pair_arrays(sol.sensed), backend=self.backend)
        kind = "on-cutoff" if sol.contacts else "interior"
        msg = f"{sol.message} (after {self.iterations} descent iterations)"
        return LocalMinimum(CONVERGED, msg, sol.positions, fin.value, sol.residual,
                            self.iterations + sol.iterations, self.count, "newton + cut-off KKT",
                            time.perf_counter() - self.t0, sol.tolerance, kind, sol,
                            fin.continuous_value)


def _first_stage(ctx: _Solve, x, meth):
    """Stage 1: minimise Phi itself, cut-off included; returns (x, a cut-off rest point or None).

    "newton": the rounded descent (when Phi_c has kinks), L-BFGS / Newton, then the early
    cut-off solves; a trust-region ``meth``: one scipy run. Assumes valid input.
    """
    if meth != "newton":
        res = ctx.trust_region(x, None, meth)
        ctx.iterations += int(res.nit)
        return np.asarray(res.x, dtype=float), None
    nl = (NeighbourList(ctx.s_d, NEIGHBOUR_SKIN * ctx.s_d)
          if ctx.backend == "compiled" and math.isfinite(ctx.s_d) else None)
    drtol = DESCENT_RTOL
    if ctx.cut and ctx.jump > 0:
        x, found = _smoothed_descent(ctx, x, nl, drtol)
        if found is not None:
            return x, found
    x, drtol = _hybrid_descent(ctx, x, nl, drtol)
    if ctx.cut:
        return _kink_attempts(ctx, x, nl, drtol)
    return x, None


def _smoothed_descent(ctx: _Solve, x, nl, drtol):
    """L-BFGS on Phi_c with its kinks rounded off, at each of SMOOTH_LEVELS in turn.

    L-BFGS creeps along the kinks of Phi_c at s_d; the rounded minimiser is a warm start for the
    exact rest condition. Stops (its stop reason): a resting cut-off point near the minimiser
    of a level (returned), else after the last level. Returns (x, found or None).
    """
    xs = x
    for level in SMOOTH_LEVELS:
        delta = level * ctx.s_d
        xs, k = descend(xs, lambda z: ctx.smoothed_eval(z, nl, delta), ctx.max_iter, drtol,
                        stop=ctx.expired)
        ctx.iterations += k
        near = cfm.near_contact_pairs(xs.reshape(ctx.n, 2), ctx.s_d, 2 * level)
        if near:
            found = ctx.on_cutoff(xs, near, resting_only=True)
            if found is not None:
                return xs, found
    return xs, None


def _hybrid_descent(ctx: _Solve, x, nl, drtol):
    """L-BFGS, then shifted Newton; back to L-BFGS with a 10x tighter target when Newton bails.

    Where Newton needs a large shift (a strongly indefinite Hessian) its steps are gradient steps
    at the price of a factorisation. Stops (its stop reason): Newton ended without bailing, a
    pair near the cut-off after L-BFGS (Newton only creeps at the kink), or HYBRID_ROUNDS
    rounds. Returns (x, the descent target reached).
    """
    for _hybrid in range(HYBRID_ROUNDS):
        x, k = descend(x, lambda z: ctx.count_eval(z, nl), ctx.max_iter, drtol,
                       stop=ctx.stop_at_cutoff)
        ctx.iterations += k
        if ctx.cut and cfm.near_contact_pairs(x.reshape(ctx.n, 2), ctx.s_d):
            break
        x, k, bailed = newton(x, lambda z, h=True: ctx.evaluate(z, None, h), ctx.rtol,
                              ctx.max_iter, ctx.step_cap,
                              bail_tau=NEWTON_BAIL_TAU if _hybrid < HYBRID_ROUNDS - 1 else None,
                              budget=ctx.budget)
        ctx.iterations += k
        if not bailed:
            break
        drtol *= 0.1
    return x, drtol


def _kink_attempts(ctx: _Solve, x, nl, drtol):
    """Early cut-off solves where the descent stalled at a kink of Phi_c, descending on between.

    Before the last try only a resting point (not a saddle of the contact set) ends the descent.
    Stops (its stop reason): no pair near the cut-off, a cut-off rest point (returned), or
    KINK_ATTEMPTS + 1 tries. Returns (x, found or None).
    """
    for attempt in range(KINK_ATTEMPTS + 1):
        if not cfm.near_contact_pairs(x.reshape(ctx.n, 2), ctx.s_d):
            break
        found = ctx.on_cutoff(x, None, resting_only=attempt < KINK_ATTEMPTS)
        if found is not None:
            return x, found
        last = attempt == KINK_ATTEMPTS - 1   # the last descent runs on without the kink stop
        x, k = descend(x, lambda z: ctx.count_eval(z, nl), ctx.max_iter, drtol,
                       stop=ctx.expired if last else ctx.stop_at_cutoff,
                       max_total=KINK_MAX_ITER if ctx.jump > 0 else DESCENT_MAX_ITER)
        ctx.iterations += k
    return x, None


@dataclass(frozen=True)
class _ActiveSet:
    """Where :func:`_active_set` stopped: the point, consistency, rounds run, a cycle seen."""

    x: np.ndarray
    consistent: bool
    rounds: int
    cycled: bool


def _active_set(ctx: _Solve, x, meth) -> _ActiveSet:
    """Stage 2: freeze the sensed pairs, minimise that smooth branch of Phi, polish, re-sense.

    A point is a rest point of (eq. 10) only when the pairs sensed there are the frozen ones.
    Stops (its stop reason): consistent; a sensed set seen before (a cycle: a pair at the
    cut-off); the budget; or MAX_ACTIVE_SET_ROUNDS rounds. Assumes valid input.
    """
    n, consistent, rounds, seen, cycled = ctx.n, False, 0, set(), False
    for rounds in range(1, MAX_ACTIVE_SET_ROUNDS + 1):
        frozen = sensed_pairs(x.reshape(n, 2), ctx.s_d)
        key = (frozen[0].tobytes(), frozen[1].tobytes())
        if key in seen:
            cycled = True
            break
        seen.add(key)
        if ctx.expired():
            break
        if meth == "newton":
            x, k, _ = newton(x, lambda z, h=True, fz=frozen: ctx.evaluate(z, fz, h), ctx.rtol,
                             ctx.max_iter, ctx.step_cap, budget=ctx.budget)
        else:
            tol = ctx.terms(x, frozen).tolerance(ctx.rtol)
            if rounds > 1:
                res = ctx.trust_region(x, frozen, meth)
                x = np.asarray(res.x, dtype=float)
                ctx.iterations += int(res.nit)
            x, k = newton_polish(x, n, ctx.potential, ctx.alpha1, ctx.reference, tol,
                                 pairs=frozen, backend=ctx.backend)
        ctx.iterations += k
        now = sensed_pairs(x.reshape(n, 2), ctx.s_d)
        consistent = (len(now[0]) == len(frozen[0]) and np.array_equal(now[0], frozen[0])
                      and np.array_equal(now[1], frozen[1]))
        if consistent:
            break
    return _ActiveSet(x, consistent, rounds, cycled)


def _hand_off(ctx: _Solve, x):
    """The cut-off rest point where the active set did not settle (a pair at s_d), or None.

    Stops (its stop reason): the first contact band (CONTACT_RTOL, then 1e-3) that solves, or
    MAX_CUTOFF_SOLVES cut-off solves in all (reasons kept in ``ctx.cut_why``).
    """
    for band in (cfm.CONTACT_RTOL, 1e-3):
        found = ctx.on_cutoff(x, cfm.near_contact_pairs(x.reshape(ctx.n, 2), ctx.s_d, band))
        if found is not None:
            return found
    return None


def _result(ctx: _Solve, x, method, act: _ActiveSet) -> LocalMinimum:
    """The interior outcome: CONVERGED iff consistent and within the tolerance, else why not."""
    final = ctx.terms(x)
    residual = float(np.max(np.abs(final.gradient)))
    tol = final.tolerance(ctx.rtol)
    ok = within_tolerance(residual, tol) and act.consistent
    why = ("" if act.consistent else
           "; the sensed pairs cycled (a pair sits at the cut-off)" if act.cycled else
           "; the sensed pairs kept changing (a pair sits at the cut-off)")
    if not ok and ctx.cut_why:
        why += f"; the cut-off rest point solve: {ctx.cut_why[-1]}"
    if not ok and ctx.expired():
        why += f"; {ctx.budget.reason()}"
    its, rounds = ctx.iterations, act.rounds
    msg = (f"||grad Phi||_inf = {residual:.3g} <= {tol:.3g} after {its} iterations "
           f"({rounds} active-set round(s))" if ok else
           f"||grad Phi||_inf = {residual:.3g} (required <= {tol:.3g}) after {its} "
           f"iterations, {rounds} active-set round(s){why}")
    return LocalMinimum(CONVERGED if ok else NOT_CONVERGED, msg, x.reshape(ctx.n, 2), final.value,
                        residual, its, ctx.count, method, time.perf_counter() - ctx.t0, tol,
                        phi_continuous=final.continuous_value)
