"""The iterations inside one local solve of Phi (:mod:`.local`): L-BFGS descent, shifted Newton,
Levenberg-Marquardt polish, and the neighbour list and kink rounding that feed them.

Each kernel assumes valid input (a ``[potential]`` section, an (N, 2) start flattened, a resolved
backend): :func:`~.local.minimize_phi` validates once. Their stop rules and the measurements behind
the constants: docs/formation_solver.md.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
import scipy.sparse as sp

from .phi import PhiTerms, candidate_pairs, evaluate_phi, within_tolerance
from .spectrum import DENSE_SPECTRUM_MAX, cholesky_solver

__all__ = ["NeighbourList", "round_kinks", "descend", "newton", "newton_polish"]

#: Smallest Newton shift tau / max|H_kk|: above Cholesky rounding, below the softest modes.
NEWTON_TAU_FLOOR = 1e-12
#: First shift / max|H_kk| tried after a failed factorisation (then x10 per failure).
NEWTON_TAU_START = 1e-6
NEWTON_MAX_SHIFTS = 40
NEWTON_MAX_BACKTRACKS = 30
#: Trial points per Newton iteration over all shifts: bounds the work at a kink of Phi_c.
NEWTON_MAX_TRIALS = 90
#: L-BFGS stops at ||grad Phi||_inf <= DESCENT_RTOL times the start's force scale.
DESCENT_RTOL = 1e-3
DESCENT_MAX_ITER = 3000
#: L-BFGS stops at a kink of Phi_c once Phi_c fell by < KINK_FTOL (relative) in KINK_WINDOW steps.
KINK_WINDOW = 10
KINK_FTOL = 1e-4
#: Restarts of L-BFGS with the target re-set from the current force scale.
DESCENT_ROUNDS = 6
#: Consecutive large-shift Newton steps before it hands back to L-BFGS (see ``bail_tau``).
NEWTON_BAIL_COUNT = 3
#: Sufficient-decrease constant of the Armijo test.
NEWTON_ARMIJO = 1e-4
#: Newton stops when its best residual has not improved by 10% over this many steps (a kink).
NEWTON_STALL_STEPS = 40
#: Iteration cap of the sparse least-squares solve inside one Levenberg-Marquardt step.
LSMR_MAXITER = 2000


class NeighbourList:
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
            self.pairs = candidate_pairs(P, self.s_d + self.skin, sort=False)
            self.builds += 1
        return self.pairs


def round_kinks(t, P, ci, cj, s_d, jump, delta):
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


def descend(x, evaluate, max_iter, descent_rtol=None, stop=None, max_total=DESCENT_MAX_ITER):
    """L-BFGS on Phi (gradient only) until ||grad Phi||_inf <= DESCENT_RTOL * force scale
    (of the current point).

    Far from a minimum the Hessian is indefinite and a Newton iteration, which costs a
    factorisation, is little better than a gradient step; L-BFGS steps cost one evaluation of
    the pair terms. Returns the point and the number of iterations.

    Stops (its stop reasons): the target met, ``max_total`` iterations, a round of no steps, or
    ``stop`` (the kink of Phi_c at the cut-off, or the budget). Assumes valid input.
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


def newton(x, evaluate, rtol, max_iter, step_cap, bail_tau=None, budget=None):
    """Line-search Newton on Phi with a positive-definite shift: (x, accepted steps, bailed).

    Each iteration factors H + tau I (:func:`_shifted_step`), trying tau = max(tau_prev / 10,
    NEWTON_TAU_FLOOR h) first (tau_prev itself when that needed a second try), h = max |H_kk|:
    at a minimum the shift is the floor, so the steps are Newton's and convergence is quadratic
    (up to the exact rotation zero mode, along which grad Phi has no component).

    Stops (its stop reasons): ||grad Phi||_inf <= tolerance; no step accepted; the Hessian
    overflowed; the best residual has not improved by 10% in NEWTON_STALL_STEPS steps (a kink
    of Phi_c at the cut-off, where Newton creeps); the ``budget`` ran out; or (``bail_tau``
    given) NEWTON_BAIL_COUNT consecutive steps needed tau > bail_tau h, returned as bailed.
    Assumes valid input (see the module docstring).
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
        # a shift that keeps being needed then costs one factorisation per iteration, not two
        tau = max(tau if failed_first else tau / 10.0, NEWTON_TAU_FLOOR * h)
        xn, tn, tau, failed_first = _shifted_step(x, t, H, evaluate, tau, h, step_cap)
        if xn is None:
            break
        x, t = xn, tn
        accepted += 1
        big = big + 1 if bail_tau is not None and tau > bail_tau * h else 0
        if big >= NEWTON_BAIL_COUNT:
            return x, accepted, True
    return x, accepted, False


def _shifted_step(x, t, H, evaluate, tau, h, step_cap):
    """One Newton iteration: the smallest shift tau (x10 per failure) whose step is accepted.

    The step solves (H + tau I) p = -g, is capped at ``step_cap`` per robot and backtracked
    (Armijo) on Phi; once the decrease of Phi drowns in its rounding (``PhiTerms.value_noise``)
    a step is accepted when ||grad Phi||_2 decreases and Phi rises by no more than that
    rounding. Stops after NEWTON_MAX_SHIFTS shifts or NEWTON_MAX_TRIALS trial points. Returns
    (point, terms, tau, a factorisation failed), the point None when no step was accepted.
    """
    g = t.gradient
    failed = False
    with np.errstate(over="ignore"):   # alpha1 = 1e-300: |g|^2 = inf still compares right
        gnorm2 = float(g @ g)
    trials = 0
    for _shift in range(NEWTON_MAX_SHIFTS):
        if trials >= NEWTON_MAX_TRIALS:
            break
        solve = cholesky_solver(H, tau)
        if solve is None:
            failed = True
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
                return xn, tn, tau, failed
            a *= 0.5
        tau = max(10.0 * tau, NEWTON_TAU_START * h)   # a shorter, more gradient-like step
    return None, None, tau, failed


def newton_polish(x, n, potential, alpha1, reference, tol, max_iter: int = 30, pairs=None,
                   backend=None):
    """Levenberg-Marquardt steps on the equations grad Phi = 0 (Jacobian: the Hessian).

    The trust-region methods accept steps by the decrease of Phi, which stalls once that
    decrease falls below the rounding of Phi itself (|Phi| ~ 1e3 has ulp ~ 1e-13); the residual
    ||grad Phi|| has no such floor, so the last digits are won here. Each step minimises
    ||H p + g||^2 + mu ||p||^2, which stays well posed on the very soft modes of collapsed
    clusters (eigenvalues down to 1e-8 of the largest) and on the exact symmetry modes.
    Returns the point and the number of accepted steps.

    Stops (its stop reasons): ||grad Phi||_inf <= ``tol``, ``max_iter`` steps, or the damping mu
    past 1e6 ||H||^2 (no step decreases the residual). Assumes valid input.
    """
    import scipy.sparse.linalg as spla

    t = evaluate_phi(x.reshape(n, 2), potential, alpha1, reference, pairs=pairs, backend=backend)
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
        tn = evaluate_phi(xn.reshape(n, 2), potential, alpha1, reference, pairs=pairs,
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
