"""Local minimisation of Phi (:mod:`.phi`): from one start to one rest point of (eq. 10).

Local minima are found by L-BFGS on the continuous energy Phi_c down to a coarse residual, then
a line-search Newton method on the exact Hessian made positive definite by a shift
(:func:`_newton`), then the same Newton iteration on the frozen set of sensed pairs until the
pairs sensed at the result are the ones used (active-set consistency). When pairs end on the
sensing cut-off, the non-smooth rest point is found by :mod:`.cutoff`. The residual
||grad Phi||_inf is returned as evidence and decides convergence; no stage runs to an iteration
limit: a stalled residual, a revisited sensed set or the :class:`~.budget.Budget` stop it.
scipy's trust-region methods remain available (``method=``).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
import scipy.linalg as sla
import scipy.optimize as so
import scipy.sparse as sp

from ..params import PotentialParams, require_section
from .. import _blas
from .phi import (CONVERGED, GRAD_RTOL, NOT_CONVERGED, PhiTerms,
                  candidate_pairs as _candidate_pairs, phi_terms, resolve_backend as _backend,
                  sensed_pairs, within_tolerance)
from . import cutoff as cfm
from .budget import Budget
from .spectrum import DENSE_FACTOR_MAX, DENSE_SPECTRUM_MAX, cholesky_solver as _cholesky

__all__ = ["METHODS", "LocalMinimum", "minimize_phi", "reference_spacing"]

#: The trust-region stage is asked for ||grad Phi||_2 <= TRUST_GTOL_FACTOR * tolerance (it
#: usually stops earlier, when the decrease of Phi drowns in rounding); a Levenberg-Marquardt
#: polish on the residual then finishes (see :func:`_newton_polish`). Asking the trust region
#: for the full accuracy matters on soft, anharmonic modes, where a Newton step overshoots.
TRUST_GTOL_FACTOR = 0.1
#: Rounds of "freeze the sensed pairs, polish, re-sense" before giving up on consistency.
MAX_ACTIVE_SET_ROUNDS = 8
#: Above this number of unknowns the minimiser uses trust-krylov (Hessian-vector products).
DENSE_SOLVER_MAX = 1200
#: Solvers of :func:`minimize_phi` (the first is the default).
METHODS = ("newton", "trust-krylov", "trust-exact")
#: Newton (:func:`_newton`): smallest shift tau / max|H_kk| tried; rounding of the Cholesky
#: factors is ~1e-16 relative, and the softest genuine modes seen (collapsed clusters of the
#: Fig. 5 set) are ~1e-9 relative, so 1e-12 leaves the Newton step intact.
NEWTON_TAU_FLOOR = 1e-12
#: First shift / max|H_kk| tried after a failed factorisation (then x10 per failure).
NEWTON_TAU_START = 1e-6
NEWTON_MAX_SHIFTS = 40
NEWTON_MAX_BACKTRACKS = 30
#: Trial points per Newton iteration over all shifts (40 shifts x 30 backtracks = 1200
#: evaluations were spent per iteration at a kink of Phi_c before this cap).
NEWTON_MAX_TRIALS = 90
#: Stage 1 of "newton" (:func:`_descend`): L-BFGS until ||grad Phi||_inf <= this times the
#: force scale of the start, at most DESCENT_MAX_ITER iterations.
DESCENT_RTOL = 1e-3
DESCENT_MAX_ITER = 3000
#: L-BFGS is stopped at a kink of Phi_c when a pair is near the cut-off and Phi_c fell by less
#: than KINK_FTOL (relative) over the last KINK_WINDOW iterations (measured, item-1 set of issue
#: 11 at N = 20: L-BFGS spent 90% of 1000+ iterations per start creeping there).
KINK_WINDOW = 10
KINK_FTOL = 1e-4
#: Half-width of the rounded kinks of the warm-start descent, in units of s_d. Its minimiser
#: has the cut-off pairs within ~SMOOTH_RTOL s_d of s_d, and the exact solve starts there.
SMOOTH_RTOL = 0.01
#: The rounding is tightened in these steps (units of s_d) when the first minimiser's contact
#: set does not solve to a resting point: 1e-3 separates pairs 1e-2 s_d apart in distance.
SMOOTH_LEVELS = (SMOOTH_RTOL, 1e-3)
#: L-BFGS iterations per early try on the kinked Phi_c once the rounded descent has been tried
#: (measured: 3000+ iterations creeping along kinks of a jammed packing, 2 s at N = 50).
KINK_MAX_ITER = 300
#: Cut-off solves per local solve (each costs up to ~0.3 s at N = 50 with a jammed band).
MAX_CUTOFF_SOLVES = 4
#: Early cut-off solves tried during the descent before it runs on without the kink stop.
KINK_ATTEMPTS = 3
#: Restarts of L-BFGS with the target re-set from the current force scale.
DESCENT_ROUNDS = 6
#: Skin of the L-BFGS stage's neighbour list, in units of s_d (:class:`_NeighbourList`).
NEIGHBOUR_SKIN = 0.1
#: Stage 1 alternates L-BFGS and Newton at most HYBRID_ROUNDS times: Newton hands back to
#: L-BFGS after NEWTON_BAIL_COUNT consecutive steps with shift tau > NEWTON_BAIL_TAU max|H_kk|
#: (measured, short-range set, N = 1000 from a random disc: 177 Newton steps at tau ~ 0.01-0.1
#: max|H_kk|, 21 s, where L-BFGS steps cost 5 ms).
HYBRID_ROUNDS = 4
NEWTON_BAIL_TAU = 1e-3
NEWTON_BAIL_COUNT = 3
#: Sufficient-decrease constant of the Armijo test.
NEWTON_ARMIJO = 1e-4
#: Largest displacement of one robot in one Newton step, in units of the pair spacing r*.
NEWTON_STEP_CAP = 1.0
#: Newton stops when its best residual has not improved by 10% over this many steps: near a
#: minimum it converges quadratically, on the soft modes of collapsed clusters linearly but
#: steadily (the Fig. 5 set at N = 50 needs ~300 steps), so 40 steps without a 10% gain means a
#: kink or a flat region, where more steps only cost time.
NEWTON_STALL_STEPS = 40
#: Iteration cap of the sparse least-squares solve inside one Levenberg-Marquardt step.
LSMR_MAXITER = 2000


def reference_spacing(potential) -> float:
    """r* (Theorem 1) when it exists, else sqrt(min(l_a, l_r)): the length scale of steps."""
    from ..pair import closed_form_spacing

    r = closed_form_spacing(potential)
    return r if r is not None else math.sqrt(min(potential.l_a, potential.l_r))


_reference_spacing = reference_spacing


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
        :func:`_newton`. "trust-krylov" / "trust-exact" are scipy's trust-region methods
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
    n = P0.shape[0]
    if method is None:
        method = "newton"
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}, got {method!r}")
    backend = _backend(backend)
    count = [0]

    def trust_region(x, pairs, meth):
        cache: dict = {}

        def terms(z):
            key = z.tobytes()
            if cache.get("key") != key:
                count[0] += 1
                cache["key"] = key
                cache["t"] = phi_terms(z.reshape(n, 2), potential, alpha1, reference,
                                       pairs=pairs, backend=backend)
            return cache["t"]

        def dense_hessian(z):
            H = terms(z).hessian
            return H.toarray() if sp.issparse(H) else H

        second = ({"hess": dense_hessian} if meth == "trust-exact" else
                  {"hessp": lambda z, p: terms(z).hessian @ p})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the status is judged below from the residual
            return so.minimize(lambda z: terms(z).continuous_value, x, jac=lambda z: terms(z).gradient,
                               method=meth, **second,
                               options={"gtol": TRUST_GTOL_FACTOR * terms(x).tolerance(rtol),
                                        "maxiter": max_iter})

    # The Newton systems are factored densely up to DENSE_FACTOR_MAX unknowns: assemble so.
    fmt = False if 2 * n <= DENSE_FACTOR_MAX else None

    def count_eval(z, nl):
        count[0] += 1
        P = z.reshape(n, 2)
        return phi_terms(P, potential, alpha1, reference, hessian=False, backend=backend,
                         candidates=nl(P) if nl is not None else None)

    def smoothed_eval(z, nl, delta):
        """Phi_c with each pair's kink at s_d rounded off over |r - s_d| < delta (a warm start
        only: see :func:`_round_kinks`)."""
        t = count_eval(z, nl)
        P = z.reshape(n, 2)
        ci, cj = nl(P) if nl is not None else _candidate_pairs(P, s_d + delta, sort=False)
        return _round_kinks(t, P, ci, cj, s_d, jump, delta)

    def evaluate(z, pairs, hessian=True):
        count[0] += 1
        return phi_terms(z.reshape(n, 2), potential, alpha1, reference, hessian=hessian,
                         pairs=pairs, backend=backend, sparse=fmt)

    x = P0.ravel().copy()
    if n < 2 and math.isinf(alpha1):
        t = phi_terms(P0, potential, alpha1, reference, hessian=False, backend=backend)
        return LocalMinimum(CONVERGED, "a single robot without pull is at rest anywhere",
                            P0.copy(), t.value, float(np.max(np.abs(t.gradient), initial=0.0)),
                            0, 1, "none", time.perf_counter() - t0, t.tolerance(rtol))
    if method == "newton":
        methods = ["newton"]
    else:
        methods = [method] + (["trust-exact"] if method != "trust-exact"
                              and 2 * n <= DENSE_SOLVER_MAX else [])
    step_cap = NEWTON_STEP_CAP * _reference_spacing(potential)
    s_d = potential.sensing_distance
    cut = math.isfinite(s_d) and n >= 2
    cut_why: list[str] = []
    jump = cfm.contact_jump(potential) if cut else math.nan
    cycled = False

    def stop_at_cutoff(z):
        """L-BFGS restarts do not help at a kink of Phi_c; a cut-off pair or the budget ends them."""
        return ((cut and bool(cfm.near_contact_pairs(z.reshape(n, 2), s_d)))
                or (budget is not None and budget.expired()))

    def on_cutoff(z, contacts, resting_only=False):
        """The cut-off rest point near z as a LocalMinimum, or None (reason kept)."""
        if len(cut_why) >= MAX_CUTOFF_SOLVES:
            return None
        sol = cfm.solve_on_cutoff(z.reshape(n, 2), potential, alpha1, reference,
                                  contacts=contacts, rtol=rtol, budget=budget, backend=backend,
                                  inequality_fallback=not cut_why)
        if not sol.success:
            cut_why.append(sol.message)
            return None
        if resting_only and sol.stability()[0] not in ("strict_minimum", "degenerate"):
            cut_why.append(f"the cut-off rest point found is a {sol.stability()[0]}")
            return None
        # Phi with exactly the pairs S sensed: a pair at |d| = s_d is not sensed (strict <),
        # whichever side of s_d rounding left it on
        fin = phi_terms(sol.positions, potential, alpha1, reference, hessian=False,
                        pairs=cfm.pair_arrays(sol.sensed), backend=backend)
        kind = "on-cutoff" if sol.contacts else "interior"
        return LocalMinimum(CONVERGED, f"{sol.message} (after {iterations} descent iterations)",
                            sol.positions, fin.value, sol.residual, iterations + sol.iterations,
                            count[0], "newton + cut-off KKT", time.perf_counter() - t0,
                            sol.tolerance, kind, sol, fin.continuous_value)
    iterations = 0
    consistent = False
    rounds = 0
    for meth in methods:
        # Stage 1: minimise Phi itself, cut-off included.
        if meth == "newton":
            nl = (_NeighbourList(potential.sensing_distance,
                                 NEIGHBOUR_SKIN * potential.sensing_distance)
                  if backend == "compiled" and math.isfinite(potential.sensing_distance) else None)
            # L-BFGS, then Newton; where Newton needs a large shift (strongly indefinite
            # Hessian: its steps are gradient steps at the price of a factorisation), back to
            # L-BFGS with a 10x tighter target.
            drtol = DESCENT_RTOL
            if cut and jump > 0:
                # Phi_c has a kink wherever a pair crosses s_d, and L-BFGS creeps along kinks
                # (1000+ iterations at N = 30 on the item-1 set of issue 11); descend first on
                # a version with the kinks rounded off, then solve the exact rest condition.
                xs = x
                for level in SMOOTH_LEVELS:
                    delta = level * s_d
                    xs, k = _descend(xs, lambda z: smoothed_eval(z, nl, delta), max_iter,
                                     drtol, stop=lambda z: budget is not None and budget.expired())
                    iterations += k
                    near = cfm.near_contact_pairs(xs.reshape(n, 2), s_d, 2 * level)
                    if near:
                        found = on_cutoff(xs, near, resting_only=True)
                        if found is not None:
                            return found
                x = xs
            for _hybrid in range(HYBRID_ROUNDS):
                x, k = _descend(x, lambda z: count_eval(z, nl), max_iter, drtol,
                                stop=stop_at_cutoff)
                iterations += k
                if cut and cfm.near_contact_pairs(x.reshape(n, 2), s_d):
                    break          # at the kink of Phi_c Newton only creeps: see below
                x, k, bailed = _newton(x, lambda z, h=True: evaluate(z, None, h), rtol,
                                       max_iter, step_cap,
                                       bail_tau=NEWTON_BAIL_TAU if _hybrid < HYBRID_ROUNDS - 1
                                       else None, budget=budget)
                iterations += k
                if not bailed:
                    break
                drtol *= 0.1
            k = 0
        else:
            res = trust_region(x, None, meth)
            x, k = np.asarray(res.x, dtype=float), int(res.nit)
        iterations += k
        # The descent of Phi_c stalls at its kink when pairs rest on the cut-off: solve the
        # non-smooth rest condition there (active set + KKT), see :mod:`.cutoff`.
        if meth == "newton" and cut:
            for attempt in range(KINK_ATTEMPTS + 1):
                if not cfm.near_contact_pairs(x.reshape(n, 2), s_d):
                    break
                # a rest point the descent did not reach yet must be a resting one (not a
                # saddle of the contact set) to end the descent early; the last try takes any
                found = on_cutoff(x, None, resting_only=attempt < KINK_ATTEMPTS)
                if found is not None:
                    return found
                # stopped too early on the kink: descend on, then try again
                last = attempt == KINK_ATTEMPTS - 1
                x, k = _descend(x, lambda z: count_eval(z, nl), max_iter, drtol,
                                stop=(lambda z: budget is not None and budget.expired())
                                if last else stop_at_cutoff,
                                max_total=KINK_MAX_ITER if jump > 0 else DESCENT_MAX_ITER)
                iterations += k
        # Stage 2 (active set): freeze the sensed pairs, minimise that smooth branch of Phi and
        # polish it, re-sense; a point is a rest point of (eq. 10) only when the pairs sensed
        # there are the frozen ones and the residual is small. A sensed set seen before is a
        # cycle (a pair at the cut-off): stop, do not run the rounds out.
        consistent = False
        rounds = 0
        seen = set()
        cycled = False
        for rounds in range(1, MAX_ACTIVE_SET_ROUNDS + 1):
            frozen = sensed_pairs(x.reshape(n, 2), potential.sensing_distance)
            key = (frozen[0].tobytes(), frozen[1].tobytes())
            if key in seen:
                cycled = True
                break
            seen.add(key)
            if budget is not None and budget.expired():
                break
            if meth == "newton":
                x, k, _ = _newton(x, lambda z, h=True, fz=frozen: evaluate(z, fz, h), rtol,
                                  max_iter, step_cap, budget=budget)
            else:
                tol = phi_terms(x.reshape(n, 2), potential, alpha1, reference, hessian=False,
                                pairs=frozen, backend=backend).tolerance(rtol)
                if rounds > 1:
                    res = trust_region(x, frozen, meth)
                    x = np.asarray(res.x, dtype=float)
                    iterations += int(res.nit)
                x, k = _newton_polish(x, n, potential, alpha1, reference, tol, pairs=frozen,
                                      backend=backend)
            iterations += k
            now = sensed_pairs(x.reshape(n, 2), potential.sensing_distance)
            consistent = (len(now[0]) == len(frozen[0]) and np.array_equal(now[0], frozen[0])
                          and np.array_equal(now[1], frozen[1]))
            if consistent:
                break
        t = phi_terms(x.reshape(n, 2), potential, alpha1, reference, hessian=False,
                      backend=backend)
        if consistent and within_tolerance(float(np.max(np.abs(t.gradient))), t.tolerance(rtol)):
            method = meth
            break
        if cut and not consistent and not (budget is not None and budget.expired()):
            for band in (cfm.CONTACT_RTOL, 1e-3):
                found = on_cutoff(x, cfm.near_contact_pairs(x.reshape(n, 2), s_d, band))
                if found is not None:
                    return found
    final = phi_terms(x.reshape(n, 2), potential, alpha1, reference, hessian=False,
                      backend=backend)
    residual = float(np.max(np.abs(final.gradient)))
    tol = final.tolerance(rtol)
    ok = within_tolerance(residual, tol) and consistent
    why = ("" if consistent else
           "; the sensed pairs cycled (a pair sits at the cut-off)" if cycled else
           "; the sensed pairs kept changing (a pair sits at the cut-off)")
    if not ok and cut_why:
        why += f"; the cut-off rest point solve: {cut_why[-1]}"
    if not ok and budget is not None and budget.expired():
        why += f"; {budget.reason()}"
    msg = (f"||grad Phi||_inf = {residual:.3g} <= {tol:.3g} after {iterations} iterations "
           f"({rounds} active-set round(s))" if ok else
           f"||grad Phi||_inf = {residual:.3g} (required <= {tol:.3g}) after {iterations} "
           f"iterations, {rounds} active-set round(s){why}")
    return LocalMinimum(CONVERGED if ok else NOT_CONVERGED, msg, x.reshape(n, 2), final.value,
                        residual, iterations, count[0], method, time.perf_counter() - t0, tol,
                        phi_continuous=final.continuous_value)


class _NeighbourList:
    """Pairs within s_d + skin of a reference configuration, rebuilt only when some robot has
    moved more than skin / 2 since: every pair closer than s_d now is in the list (each end
    moved < skin / 2), so applying the cut-off to it gives exactly the sensed pairs."""

    def __init__(self, sensing_distance: float, skin: float):
        self.s_d = sensing_distance
        self.skin = skin
        self.ref = None
        self.pairs = None
        self.builds = 0

    def __call__(self, P: np.ndarray):
        if self.ref is None or float(np.max(np.einsum("ij,ij->i", P - self.ref, P - self.ref))) \
                > (0.5 * self.skin) * (0.5 * self.skin):   # x * x: inf, not OverflowError
            self.ref = P.copy()
            self.pairs = _candidate_pairs(P, self.s_d + self.skin, sort=False)
            self.builds += 1
        return self.pairs


def _round_kinks(t, P, ci, cj, s_d, jump, delta):
    """Add to Phi_c (value and gradient of ``t``) the Huber rounding of each pair's kink.

    Near s_d a sensed pair contributes ~ J (s_d - r)_+ to Phi_c (J = -u'(s_d) > 0); this
    replaces that by J (s_d + delta - r)^2 / (4 delta) on |r - s_d| < delta, which is C^1. The
    linearisation makes the result differ from Phi_c by O(|u''| delta^2) inside the band, so it
    only guides the descent; rest points are solved on the exact conditions afterwards.
    """
    if len(ci) == 0:
        return t
    d = P[ci] - P[cj]
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    band = np.abs(r - s_d) < delta
    if not np.any(band):
        return t
    d, r, ci, cj = d[band], r[band], ci[band], cj[band]
    x = s_d - r
    huber = jump * (delta + x) ** 2 / (4 * delta)
    kink = jump * np.maximum(x, 0.0)
    dcorr_dr = -jump * (delta + x) / (2 * delta) + jump * (x > 0)
    g = t.gradient.reshape(-1, 2).copy()
    e = d / np.maximum(r, 1e-300)[:, None] * dcorr_dr[:, None]
    np.add.at(g, ci, e)
    np.subtract.at(g, cj, e)
    return PhiTerms(t.value, g.ravel(), None, t.interaction, t.n_pairs, t.force_scale,
                    t.value_noise, t.pairs, t.continuous_value + float(np.sum(huber - kink)))


def _descend(x, evaluate, max_iter, descent_rtol=None, stop=None, max_total=DESCENT_MAX_ITER):
    """L-BFGS on Phi (gradient only) until ||grad Phi||_inf <= DESCENT_RTOL * force scale
    (of the current point).

    Far from a minimum the Hessian is indefinite and a Newton iteration, which costs a
    factorisation, is little better than a gradient step; L-BFGS steps cost one evaluation of
    the pair terms. Returns the point and the number of iterations.
    """
    cache: dict = {}

    def terms(z):
        key = z.tobytes()
        if cache.get("key") != key:
            cache["key"] = key
            cache["t"] = evaluate(z)
        return cache["t"]

    # The force scale of a random start (close pairs) is far above the equilibrium's, so the
    # target is re-set from the current point and L-BFGS restarted until it is met there.
    history: list[float] = []

    def watch(intermediate_result):
        # L-BFGS creeps along a kink of Phi_c (a pair on the cut-off): once ``stop`` says so
        # and Phi_c has stopped falling, hand the point to the cut-off solve.
        f = float(intermediate_result.fun)
        history.append(f)
        if stop is None or len(history) <= KINK_WINDOW:
            return
        if history[-KINK_WINDOW - 1] - f <= KINK_FTOL * max(1.0, abs(f)) and \
                stop(np.asarray(intermediate_result.x, dtype=float)):
            raise StopIteration

    nit = 0
    for _round in range(DESCENT_ROUNDS):
        t = terms(x)
        gtol = (DESCENT_RTOL if descent_rtol is None else descent_rtol) * t.force_scale
        if float(np.max(np.abs(t.gradient), initial=0.0)) <= gtol or nit >= max_total:
            break
        history.clear()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = so.minimize(lambda z: terms(z).continuous_value, x,
                              jac=lambda z: terms(z).gradient, method="L-BFGS-B",
                              callback=watch,
                              options={"gtol": gtol, "ftol": 0.0,
                                       "maxiter": max_total - nit, "maxcor": 20})
        nit += int(res.nit)
        if int(res.nit) == 0:
            break
        x = np.asarray(res.x, dtype=float)
        if stop is not None and stop(x):
            break
    return x, nit


def _newton(x, evaluate, rtol, max_iter, step_cap, bail_tau=None, budget=None):
    """Line-search Newton on Phi with a positive-definite shift; returns (x, accepted steps).

    Each iteration factors H + tau I by :func:`_cholesky`, trying tau = max(tau_prev / 10,
    NEWTON_TAU_FLOOR h) first (tau_prev itself when that needed a second try) and multiplying
    it by 10 (starting from NEWTON_TAU_START h, h = max |H_kk|) until the factorisation
    succeeds: at a minimum the shift is the floor,
    so the steps are Newton's and convergence is quadratic (up to the exact rotation zero mode,
    along which grad Phi has no component). The step is capped at ``step_cap`` per robot and
    then backtracked (Armijo) on Phi. Once the decrease of Phi drowns in its rounding
    (``PhiTerms.value_noise``), a step is accepted when ||grad Phi||_2 decreases and Phi rises
    by no more than that rounding, so the last digits of the residual are won too.
    Stops when ||grad Phi||_inf <= tolerance or no step is accepted, or (``bail_tau`` given)
    after NEWTON_BAIL_COUNT consecutive steps that needed tau > bail_tau h; returns
    (x, accepted steps, bailed). Also stops when the best residual has not improved by
    10% in NEWTON_STALL_STEPS steps (a kink of Phi_c at the cut-off, where Newton creeps) or
    the ``budget`` ran out.
    """
    t = evaluate(x)
    tau = 0.0
    failed_first = False
    accepted = 0
    big = 0
    window = []
    for _ in range(max_iter):
        g = t.gradient
        gmax = float(np.max(np.abs(g), initial=0.0))
        if within_tolerance(gmax, t.tolerance(rtol)):
            break
        window.append(gmax)
        if (len(window) > NEWTON_STALL_STEPS
                and min(window[-NEWTON_STALL_STEPS:]) > 0.9 * min(window[:-NEWTON_STALL_STEPS])):
            break
        if budget is not None and budget.expired():
            break
        H = t.hessian
        hdiag = H.diagonal() if sp.issparse(H) else np.diag(H)
        h = max(float(np.max(np.abs(hdiag), initial=0.0)), 1e-300)
        if not math.isfinite(h):    # the Hessian overflowed (l ~ 1e-300): no Newton step exists
            break
        # Lower the last working shift only after it worked at the first try (else retry it):
        # a shift that keeps being needed then costs one factorisation per iteration, not two.
        tau = max(tau if failed_first else tau / 10.0, NEWTON_TAU_FLOOR * h)
        failed_first = False
        moved = False
        with np.errstate(over="ignore"):   # alpha1 = 1e-300: |g|^2 = inf still compares right
            gnorm2 = float(g @ g)
        trials = 0
        for _shift in range(NEWTON_MAX_SHIFTS):
            if trials >= NEWTON_MAX_TRIALS:
                break
            solve = _cholesky(H, tau)
            if solve is None:
                failed_first = True
                tau = max(10.0 * tau, NEWTON_TAU_START * h)
                continue
            p = -solve(g)
            biggest = float(np.max(np.hypot(p[0::2], p[1::2]), initial=0.0))
            if biggest > step_cap:
                p *= step_cap / biggest
            slope = float(g @ p)
            a = 1.0
            for _ls in range(NEWTON_MAX_BACKTRACKS):
                xn = x + a * p
                tn = evaluate(xn)
                trials += 1
                armijo = tn.continuous_value <= t.continuous_value + NEWTON_ARMIJO * a * slope
                noise = t.value_noise + tn.value_noise
                with np.errstate(over="ignore"):   # as gnorm2: an inf square compares right
                    flat = (tn.continuous_value <= t.continuous_value + noise
                            and float(tn.gradient @ tn.gradient) < gnorm2)
                if math.isfinite(tn.continuous_value) and (armijo or flat):
                    moved = True
                    break
                a *= 0.5
            if moved:
                break
            tau = max(10.0 * tau, NEWTON_TAU_START * h)   # a shorter, more gradient-like step
        if not moved:
            break
        x, t = xn, tn
        accepted += 1
        big = big + 1 if bail_tau is not None and tau > bail_tau * h else 0
        if big >= NEWTON_BAIL_COUNT:
            return x, accepted, True
    return x, accepted, False


def _newton_polish(x, n, potential, alpha1, reference, tol, max_iter: int = 30, pairs=None,
                   backend=None):
    """Levenberg-Marquardt steps on the equations grad Phi = 0 (Jacobian: the Hessian).

    The trust-region methods accept steps by the decrease of Phi, which stalls once that
    decrease falls below the rounding of Phi itself (|Phi| ~ 1e3 has ulp ~ 1e-13); the residual
    ||grad Phi|| has no such floor, so the last digits are won here. Each step minimises
    ||H p + g||^2 + mu ||p||^2, which stays well posed on the very soft modes of collapsed
    clusters (eigenvalues down to 1e-8 of the largest) and on the exact symmetry modes.
    Returns the point and the number of accepted steps.
    """
    import scipy.sparse.linalg as spla

    t = phi_terms(x.reshape(n, 2), potential, alpha1, reference, pairs=pairs, backend=backend)
    g = t.gradient
    r2 = float(g @ g)
    mu = None
    accepted = 0
    for _ in range(max_iter):
        if float(np.max(np.abs(g))) <= tol:
            break
        H = t.hessian
        dense = not sp.issparse(H) and H.shape[0] <= DENSE_SPECTRUM_MAX
        if not dense:
            norm2 = (spla.norm(H, 1) if sp.issparse(H) else
                     float(np.max(np.sum(np.abs(H), 1)))) ** 2
        else:
            lam, V = sla.eigh(H, driver="evd")
            norm2 = float(np.max(lam ** 2))
        if mu is None:
            mu = 1e-10 * norm2
        if not dense:
            step = -spla.lsmr(spla.aslinearoperator(H), g, damp=math.sqrt(mu), atol=1e-15,
                              btol=1e-15, maxiter=LSMR_MAXITER)[0]
        else:
            step = -V @ ((lam / (lam ** 2 + mu)) * (V.T @ g))
        xn = x + step
        tn = phi_terms(xn.reshape(n, 2), potential, alpha1, reference, pairs=pairs,
                       backend=backend)
        gn = tn.gradient
        rn2 = float(gn @ gn)
        if rn2 < r2:
            x, t, g, r2 = xn, tn, gn, rn2
            mu = max(mu * 0.1, 1e-16 * norm2)
            accepted += 1
        else:
            mu *= 100.0
            if mu > 1e6 * norm2:
                break
    return x, accepted
