"""Rest points of (eq. 10) with pairs exactly on the sensing cut-off |P_i - P_j| = s_d.

Where a pair distance equals s_d the formation force of (eq. 7) jumps, so the rest points there
are not zeros of a smooth gradient. With the continuous energy Phi_c (Phi with every sensed pair
shifted by -u(s_d), :func:`~.phi.cutoff_shift`), whose gradient is the cut-off force wherever it
exists, a configuration with the pairs C on the cut-off, the pairs S sensed (|d| < s_d) and the
rest unsensed is a rest point iff 0 lies in the Clarke subdifferential of Phi_c, i.e. there are
lambda_k in [0, 1] with (``proofs/formation.md`` s. 6)::

    grad Phi_S(P) = sum_{k in C} nu_k grad h_k(P),   h_k = |P_i - P_j| - s_d = 0,
    nu_k = lambda_k J,   J = -u'(s_d) = 2 s_d A(s_d)  (the force magnitude that switches off),

Phi_S the smooth energy with the pull and the pairs S only. It is stable (every small displacement
raises Phi_c) when J > 0 and 0 < nu_k < J for every k (each cut-off pair is pushed back from
both sides: from inside by the repulsion, from outside by the rest of the formation), and the
Hessian of the Lagrangian Phi_S - sum nu_k h_k is positive definite on the tangent space
{v : grad h_k . v = 0} after the symmetry modes are removed.

:func:`solve_on_cutoff` finds such points by an active-set method: with (S, C) fixed, Newton's
method on the KKT equations (dense least-squares steps, so redundant contacts of a jammed
packing and the rotation mode do no harm); then a pair of S that left the sensing disc, or an
unsensed pair that entered it, joins C, and a pair of C whose multiplier lies outside
[min(0, J), max(0, J)] is released to the side it is pushed to. A revisited (S, C) is a cycle and
stops the search (inconclusive, with the reason), as do a stalled residual and the time budget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
import scipy.linalg as sla

from ..model import numeric as num
from ..params import PotentialParams, require_section
from . import phi as phm
from .budget import Budget, add_work
from .spectrum import ZERO_EIG_RTOL, Spectrum, symmetry_modes

__all__ = ["CUTOFF_BAND", "CutoffPair", "cutoff_pairs", "CONTACT_RTOL", "MULTIPLIER_RTOL",
           "CutoffSolution", "contact_jump", "solve_on_cutoff", "near_contact_pairs",
           "pair_arrays", "kkt_newton", "reduced_spectrum"]

#: Pairs with | |P_i - P_j| - s_d | <= CUTOFF_BAND * s_d are reported (issue 4: "within 5%").
CUTOFF_BAND = 0.05


#: A pair is taken onto the cut-off within CONTACT_RTOL * s_d (a wrong guess is released later).
CONTACT_RTOL = 1e-2
#: Constraint residual |h_k| <= H_RTOL * s_d: one Newton step past 1e-8, far above rounding.
H_RTOL = 1e-10
#: A multiplier is strictly inside (0, J) by more than MULTIPLIER_RTOL * |J| (their accuracy).
MULTIPLIER_RTOL = 1e-6
#: Newton iterations per active set, and rounds of active-set changes.
KKT_MAX_ITER = 60
MAX_ROUNDS = 12
#: The residual is "stalled" when STALL_ITER iterations in a row fail to halve it.
STALL_ITER = 8
#: Work units (:func:`~.budget.work_done`) of one KKT solve (an SVD least-squares solve of the
#: (2N + m) square system) of size KKT_SOLVE_SIZE, scaled by the cube of the size.
KKT_SOLVE_WORK = 5.0
KKT_SOLVE_SIZE = 110.0
#: The SLSQP fallback (:func:`_contact_nlp`): iterations, and the distance to s_d (units of s_d)
#: below which a constraint counts as active (SLSQP's own accuracy is ~1e-10 here).
NLP_MAX_ITER = 200
NLP_ACTIVE_RTOL = 1e-6
#: Dense KKT solves only up to this many robots (2N + contacts unknowns).
MAX_ROBOTS = 600


def contact_jump(potential) -> float:
    """J = -u'(s_d) = 2 s_d A(s_d): the pair force magnitude that switches off at the cut-off
    (positive when the pair still repels at s_d); nan without a cut-off."""
    s_d = potential.sensing_distance
    if not math.isfinite(s_d):
        return math.nan
    _, du, _ = num.radial(np.array([s_d]), potential)
    return float(-du[0])


def near_contact_pairs(P, sensing_distance: float, rtol: float = CONTACT_RTOL):
    """Pairs (i, j), i < j, with | |P_i - P_j| - s_d | <= rtol * s_d."""
    P = np.asarray(P, dtype=float)
    if not math.isfinite(sensing_distance) or P.shape[0] < 2:
        return []
    i, j = phm.candidate_pairs(P, sensing_distance * (1 + rtol))
    if len(i) == 0:
        return []
    r = np.linalg.norm(P[i] - P[j], axis=1)
    keep = np.abs(r - sensing_distance) <= rtol * sensing_distance
    return sorted(zip(i[keep].tolist(), j[keep].tolist()))


@dataclass(frozen=True)
class CutoffPair:
    """A pair within :data:`CUTOFF_BAND` of s_d: Phi jumps by ``energy_jump`` and the force by
    ``force_jump`` when it crosses the cut-off."""

    i: int
    j: int
    distance: float
    sensed: bool
    force_jump: float
    energy_jump: float

    def to_dict(self) -> dict:
        return {"i": self.i, "j": self.j, "distance": self.distance, "sensed": self.sensed,
                "force_jump": self.force_jump, "energy_jump": self.energy_jump}


def cutoff_pairs(P: ArrayLike, potential: PotentialParams, band: float = CUTOFF_BAND, *,
                 backend: str | None = None) -> list[CutoffPair]:
    """Pairs whose distance is within ``band * s_d`` of the sensing distance s_d.

    There the cut-off makes Phi discontinuous: crossing s_d switches the pair's force
    |f(d)| (eq. 7) on or off. Empty when s_d is infinite.

    Parameters
    ----------
    P : array_like, shape (N, 2)
        Robot positions.
    potential : PotentialParams
        The ``[potential]`` section (its ``sensing_distance`` is s_d).
    band : float
        Relative width of the band about s_d.
    backend : {"compiled", "casadi"} or None
        Pair terms, see :func:`~.phi.phi_terms`.

    Returns
    -------
    list of CutoffPair
        ``i``, ``j``, ``distance``, ``sensed`` (distance < s_d), ``force_jump``,
        ``energy_jump``.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT                  # s_d = 2
    >>> [(c.i, c.j, c.sensed) for c in cutoff_pairs([[0, 0], [1.999, 0]], DEFAULT.potential)]
    [(0, 1, True)]
    >>> cutoff_pairs([[0, 0], [1.0, 0]], DEFAULT.potential)
    []
    """
    require_section(potential, "potential")
    s_d = potential.sensing_distance
    P = np.asarray(P, dtype=float)
    if not math.isfinite(s_d) or P.shape[0] < 2:
        return []
    ci, cj = phm.candidate_pairs(P, s_d * (1 + band))
    pairs = np.column_stack([ci, cj])
    if pairs.size == 0:
        return []
    d = P[pairs[:, 0]] - P[pairs[:, 1]]
    r = np.linalg.norm(d, axis=1)
    near = np.abs(r - s_d) <= band * s_d
    pairs, d, r = pairs[near], d[near], r[near]
    u, f, _ = phm.eval_pairs(d, num.theta(potential), backend)
    fj = np.hypot(f[:, 0], f[:, 1])   # no overflow of |f|^2 for forces near 1e300 (c_a = 1e300)
    return [CutoffPair(int(a), int(b), float(rr), bool(rr < s_d), float(ff), float(abs(uu)))
            for (a, b), rr, ff, uu in zip(pairs, r, fj, u)]


@dataclass
class CutoffSolution:
    """Outcome of :func:`solve_on_cutoff`.

    ``status`` is ``"converged"`` (a rest point: KKT residual within tolerance, every pair on the
    side its set says, multipliers in the Filippov interval) or ``"not_converged"`` with
    ``message`` giving the reason (stalled residual, active-set cycle, time budget).
    ``contacts`` are the pairs on the cut-off with their multipliers ``nu`` and the jump
    ``jump`` = J; ``margin`` = min_k min(nu_k - lo, hi - nu_k) / |J| (> 0: strictly inside);
    ``spectrum`` is the reduced Hessian's on the tangent space (see :func:`reduced_spectrum`).
    """

    status: str
    message: str
    positions: np.ndarray
    sensed: list = field(default_factory=list)
    contacts: list = field(default_factory=list)
    nu: np.ndarray = field(default_factory=lambda: np.zeros(0))
    jump: float = math.nan
    margin: float = math.nan
    residual: float = math.inf
    tolerance: float = 0.0
    iterations: int = 0
    rounds: int = 0
    spectrum: Spectrum | None = None

    @property
    def success(self) -> bool:
        return self.status == phm.CONVERGED

    def stability(self) -> tuple[str, str]:
        """``("strict_minimum" | "saddle" | "degenerate" | "unresolved", why)``."""
        if not self.success:
            return "unresolved", "not converged"
        m = len(self.contacts)
        if m and not self.jump > 0:
            return "saddle", (f"the pair force at s_d attracts (J = -u'(s_d) = {self.jump:.3g} "
                              "<= 0): the cut-off pairs are pushed away from it on both sides")
        spec = self.spectrum
        if spec is None:
            return "unresolved", "no reduced spectrum"
        side = (f"{m} pair(s) on the cut-off, multipliers nu/J in "
                f"[{float(np.min(self.nu)) / self.jump:.4g}, "
                f"{float(np.max(self.nu)) / self.jump:.4g}] (margin {self.margin:.3g})"
                if m else "no pair on the cut-off")
        if spec.negative:
            return "saddle", (f"{side}; reduced Hessian on the tangent space has "
                              f"{spec.negative} negative eigenvalue(s)")
        if m and self.margin <= MULTIPLIER_RTOL:
            return "degenerate", (f"{side}: a multiplier sits at the end of [0, J], so a "
                                  "first-order displacement off the cut-off costs nothing")
        if spec.zero:
            return "degenerate", (f"{side}; reduced Hessian has {spec.zero} zero "
                                  "eigenvalue(s) beyond the symmetries")
        return "strict_minimum", (f"{side}, each pushed back from both sides; reduced Hessian "
                                  f"on the tangent space positive definite (smallest "
                                  f"{spec.min_eigenvalue:.3g})")


def pair_arrays(pairs):
    """Index arrays (i, j) of a list of pairs (empty int64 arrays for none)."""
    if not pairs:
        z = np.zeros(0, dtype=np.int64)
        return z, z
    a = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1])


def _constraints(P, contacts):
    """h (m,), its Jacobian (m, 2N) and the unit vectors e_k and distances r_k."""
    n = P.shape[0]
    ci, cj = pair_arrays(contacts)
    m = len(ci)
    d = P[ci] - P[cj]
    r = np.linalg.norm(d, axis=1)
    e = d / np.maximum(r, 1e-300)[:, None]
    Jh = np.zeros((m, 2 * n))
    rows = np.arange(m)
    for c in range(2):
        Jh[rows, 2 * ci + c] = e[:, c]
        Jh[rows, 2 * cj + c] = -e[:, c]
    return r, Jh, e, ci, cj


def _constraint_hessian(n, nu, e, r, ci, cj):
    """sum_k nu_k Hess h_k, Hess |d| = (I - e e^T) / r on the (i,i), (j,j) blocks, minus it on
    (i,j), (j,i)."""
    W = np.zeros((2 * n, 2 * n))
    for k in range(len(ci)):
        B = nu[k] * (np.eye(2) - np.outer(e[k], e[k])) / max(r[k], 1e-300)
        a, b = 2 * ci[k], 2 * cj[k]
        W[a:a + 2, a:a + 2] += B
        W[b:b + 2, b:b + 2] += B
        W[a:a + 2, b:b + 2] -= B
        W[b:b + 2, a:a + 2] -= B
    return W


def reduced_spectrum(P, potential, alpha1, reference, sensed, contacts, nu, *,
                     backend=None) -> Spectrum:
    """Spectrum of the Lagrangian's Hessian Phi_S - sum nu_k h_k on {v : grad h_k . v = 0},
    after removing the symmetry modes of Phi (they keep every distance)."""
    P = np.asarray(P, dtype=float)
    n = P.shape[0]
    si, sj = pair_arrays(sensed)
    t = phm.evaluate_phi(P, potential, alpha1, reference, pairs=(si, sj), sparse=False,
                      backend=backend)
    H = np.asarray(t.hessian.toarray() if hasattr(t.hessian, "toarray") else t.hessian)
    r, Jh, e, ci, cj = _constraints(P, contacts)
    L = H - _constraint_hessian(n, nu, e, r, ci, cj)
    Q = symmetry_modes(P, alpha1, reference) if n >= 2 else np.zeros((2 * n, 0))
    k = Q.shape[1]
    with np.errstate(over="ignore"):   # c_r = 1e300: the residual is inf, judged as not zero
        sym_res = float(np.max(np.linalg.norm(L @ Q, axis=0))) if k else 0.0
    Z = sla.null_space(np.vstack([Jh, Q.T])) if (len(ci) or k) else np.eye(2 * n)
    proj = 2 * n - Z.shape[1]
    if Z.shape[1] == 0:
        ev = np.zeros(0)
    else:
        ev = sla.eigvalsh(Z.T @ L @ Z)
    scale = max(float(np.max(np.abs(np.linalg.eigvalsh(L)))) if n else 1.0, 1e-300)
    zero_tol = ZERO_EIG_RTOL * scale
    neg = int(np.sum(ev < -zero_tol))
    zero = int(np.sum(np.abs(ev) <= zero_tol))
    pos = int(np.sum(ev > zero_tol))
    return Spectrum(neg, zero, pos, proj, sym_res,
                    float(ev.min()) if ev.size else math.inf,
                    float(ev.max()) if ev.size else math.inf, ev,
                    f"dense eigvalsh of the Lagrangian Hessian on the tangent space of "
                    f"{len(ci)} cut-off pair(s)")


def _multipliers(Jh, g, lo, hi, tol):
    """Multipliers nu with Jh^T nu = g, preferring the one deepest inside [lo, hi].

    Unique (least squares) when the contact Jacobian has full row rank; otherwise a linear
    programme maximises the margin t: lo + t <= nu <= hi - t, |Jh^T nu - g| <= tol. Returns
    (nu, margin); margin < 0 means no multiplier in the box satisfies the equations.
    """
    m = Jh.shape[0]
    nu = np.linalg.lstsq(Jh.T, g, rcond=None)[0] if m else np.zeros(0)
    if m == 0:
        return nu, math.inf
    margin = float(np.min(np.minimum(nu - lo, hi - nu)))
    rank = np.linalg.matrix_rank(Jh)
    if rank == m or margin > 0:
        return nu, margin
    from scipy.optimize import linprog

    A = Jh.T
    nvar = m + 1
    c = np.zeros(nvar)
    c[-1] = -1.0
    A_ub = np.vstack([np.hstack([A, np.zeros((A.shape[0], 1))]),
                      np.hstack([-A, np.zeros((A.shape[0], 1))]),
                      np.hstack([-np.eye(m), np.ones((m, 1))]),
                      np.hstack([np.eye(m), np.ones((m, 1))])])
    b_ub = np.concatenate([g + tol, -g + tol, -lo * np.ones(m), hi * np.ones(m)])
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * nvar, method="highs")
    if res.status == 0:
        return res.x[:m], float(res.x[-1])
    return nu, margin


def kkt_newton(x, n, potential, alpha1, reference, sensed, contacts, rtol, budget, backend):
    """Newton's method on grad Phi_S - Jh^T nu = 0, h = 0 for fixed (S, C).

    Returns (x, nu, converged, residual, tolerance, iterations, why)."""
    si, sj = pair_arrays(sensed)
    s_d = potential.sensing_distance
    h_tol = H_RTOL * s_d

    def residual(z, nu):
        P = z.reshape(n, 2)
        t = phm.evaluate_phi(P, potential, alpha1, reference, pairs=(si, sj), sparse=False,
                          backend=backend)
        r, Jh, e, ci, cj = _constraints(P, contacts)
        R1 = t.gradient - Jh.T @ nu
        R2 = r - s_d
        return t, r, Jh, e, ci, cj, R1, R2

    t, r, Jh, e, ci, cj, R1, R2 = residual(x, np.zeros(len(contacts)))
    nu = np.linalg.lstsq(Jh.T, t.gradient, rcond=None)[0] if len(contacts) else np.zeros(0)
    t, r, Jh, e, ci, cj, R1, R2 = residual(x, nu)
    m = len(contacts)
    stall = 0
    it = 0
    why = ""
    for it in range(1, KKT_MAX_ITER + 1):
        g_tol = t.tolerance(rtol)
        res_g = float(np.max(np.abs(R1), initial=0.0))
        res_h = float(np.max(np.abs(R2), initial=0.0))
        if phm.within_tolerance(res_g, g_tol) and res_h <= h_tol:
            return x, nu, True, res_g, g_tol, it - 1, ""
        if budget is not None and budget.expired():
            why = budget.reason()
            break
        merit = (res_g / g_tol) ** 2 + (res_h / h_tol) ** 2
        H = np.asarray(t.hessian.toarray() if hasattr(t.hessian, "toarray") else t.hessian)
        L = H - _constraint_hessian(n, nu, e, r, ci, cj)
        K = np.block([[L, -Jh.T], [Jh, np.zeros((m, m))]])
        rhs = -np.concatenate([R1, R2])
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(rhs))):
            why = "the KKT system is not finite (the Hessian of Phi overflowed)"
            break
        add_work(KKT_SOLVE_WORK * (K.shape[0] / KKT_SOLVE_SIZE) ** 3)
        step = sla.lstsq(K, rhs, lapack_driver="gelsd", cond=1e-13)[0]
        dx, dnu = step[:2 * n], step[2 * n:]
        # at most a fifth of s_d per robot and step: Newton from a kink point can overshoot
        big = float(np.max(np.hypot(dx[0::2], dx[1::2]), initial=0.0))
        cap = 0.2 * s_d
        a = min(1.0, cap / big) if big > 0 else 1.0
        accepted = False
        for _ls in range(30):
            xn, nun = x + a * dx, nu + a * dnu
            tn, rn, Jn, en, cin, cjn, R1n, R2n = residual(xn, nun)
            mn = ((float(np.max(np.abs(R1n), initial=0.0)) / tn.tolerance(rtol)) ** 2
                  + (float(np.max(np.abs(R2n), initial=0.0)) / h_tol) ** 2)
            if math.isfinite(mn) and mn < merit:
                accepted = True
                break
            a *= 0.5
        if not accepted:
            why = "no Newton step lowers the KKT residual"
            break
        stall = stall + 1 if mn > 0.25 * merit else 0
        x, nu = xn, nun
        t, r, Jh, e, ci, cj, R1, R2 = tn, rn, Jn, en, cin, cjn, R1n, R2n
        if stall >= STALL_ITER:
            why = f"the KKT residual stalled ({STALL_ITER} steps without halving)"
            break
    else:
        why = f"{KKT_MAX_ITER} Newton steps"
    res_g = float(np.max(np.abs(R1), initial=0.0))
    return x, nu, False, res_g, t.tolerance(rtol), it, why


def _contact_nlp(x0, n, potential, alpha1, reference, sensed, contacts, budget, backend):
    """min Phi_S subject to |P_i - P_j| >= s_d on ``contacts`` (SLSQP, dense): the pairs that
    end within NLP_ACTIVE_RTOL s_d of s_d are the active ones. Returns (x, active) or
    (None, []) when SLSQP fails."""
    from scipy.optimize import minimize

    si, sj = pair_arrays(sensed)
    s_d = potential.sensing_distance
    scale = max(phm.evaluate_phi(x0.reshape(n, 2), potential, alpha1, reference, pairs=(si, sj),
                              hessian=False, backend=backend).force_scale, 1e-300) * s_d

    def fun(z):
        t = phm.evaluate_phi(z.reshape(n, 2), potential, alpha1, reference, pairs=(si, sj),
                          hessian=False, backend=backend)
        return t.continuous_value / scale, t.gradient / scale

    def cons(z):
        return (_constraints(z.reshape(n, 2), contacts)[0] - s_d) / s_d

    def cons_jac(z):
        return _constraints(z.reshape(n, 2), contacts)[1] / s_d

    res = minimize(fun, x0, jac=True, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
                   options={"maxiter": NLP_MAX_ITER, "ftol": 1e-14})
    if not np.all(np.isfinite(res.x)):
        return None, []
    h = cons(res.x)
    active = [c for c, v in zip(contacts, h) if abs(v) <= NLP_ACTIVE_RTOL]
    return np.asarray(res.x, dtype=float), active


def solve_on_cutoff(P0, potential, alpha1=math.inf, reference=(0.0, 0.0), *, contacts=None,
                    rtol: float = phm.GRAD_RTOL, budget: Budget | None = None,
                    backend=None, inequality_fallback: bool = True) -> CutoffSolution:
    """Rest point of (eq. 10) near ``P0`` with some pairs on the cut-off (active-set method).

    ``contacts`` are the initial pairs on the cut-off (default: :func:`near_contact_pairs`).
    ``inequality_fallback`` allows one SLSQP solve with |d| >= s_d on the contacts when the
    equality KKT solve fails (:func:`_contact_nlp`).
    The returned :class:`CutoffSolution` may end with no contact at all (a smooth rest point
    reached from a start near the cut-off); its ``stability()`` classifies the result.
    """
    require_section(potential, "potential")
    P0 = np.asarray(P0, dtype=float)
    n = P0.shape[0]
    s_d = potential.sensing_distance
    if not math.isfinite(s_d):
        return CutoffSolution("not_converged", "no cut-off (s_d = inf)", P0.copy())
    if n > MAX_ROBOTS:
        return CutoffSolution("not_converged", f"more than {MAX_ROBOTS} robots: the dense KKT "
                              "solve of the cut-off rest point is not attempted", P0.copy())
    J = contact_jump(potential)
    lo, hi = min(0.0, J), max(0.0, J)
    C = set(near_contact_pairs(P0, s_d) if contacts is None else
            (tuple(sorted(c)) for c in contacts))
    si, sj = phm.sensed_pairs(P0, s_d)
    S = set(zip(si.tolist(), sj.tolist())) - C
    x = P0.ravel().copy()
    seen = set()
    nlp_tried = not inequality_fallback
    iterations = 0
    why = ""
    for rounds in range(1, MAX_ROUNDS + 1):
        key = (frozenset(S), frozenset(C))
        if key in seen:
            why = f"active-set cycle after {rounds - 1} round(s)"
            break
        seen.add(key)
        sensed, contacts_l = sorted(S), sorted(C)
        x0 = x.copy()
        x, nu, ok, res, tol, k, why = kkt_newton(x, n, potential, alpha1, reference, sensed,
                                                 contacts_l, rtol, budget, backend)
        iterations += k
        if not ok and contacts_l and not nlp_tried:
            # a jammed packing's band holds more pairs than touch: let inequalities pick them
            nlp_tried = True
            xn, active = _contact_nlp(x0, n, potential, alpha1, reference, sensed, contacts_l,
                                      budget, backend)
            if xn is not None:
                x = xn
                C = set(active)
                continue
        if not ok:
            why = f"KKT solve on {len(contacts_l)} cut-off pair(s) not converged: {why}"
            break
        P = x.reshape(n, 2)
        if _move_crossed_pairs(P, S, C, s_d):
            continue
        nu, margin = _contact_multipliers(P, potential, alpha1, reference, sensed, contacts_l,
                                          lo, hi, rtol, backend)
        if len(contacts_l) and margin < -MULTIPLIER_RTOL * max(abs(J), 1e-300):
            _release_contact(S, C, contacts_l, nu, lo, hi, J)
            continue
        spec = reduced_spectrum(P, potential, alpha1, reference, sensed, contacts_l, nu,
                                backend=backend)
        return _converged_solution(P, sensed, contacts_l, nu, J, margin, res, tol, iterations,
                                   rounds, spec)
    else:
        why = f"{MAX_ROUNDS} active-set rounds without a consistent set"
    return CutoffSolution(phm.NOT_CONVERGED, why, x.reshape(n, 2).copy(),
                          iterations=iterations, rounds=len(seen))


def _move_crossed_pairs(P, S, C, s_d) -> bool:
    """Put each pair on the side its set says (a pair on s_d exactly is unsensed): sensed pairs
    that left the disc and unsensed pairs that entered it join C. True when a set changed."""
    h_tol = H_RTOL * s_d
    changed = False
    for pr in list(S):
        if np.linalg.norm(P[pr[0]] - P[pr[1]]) >= s_d - h_tol:
            S.discard(pr)
            C.add(pr)
            changed = True
    ai, aj = phm.sensed_pairs(P, s_d + h_tol)
    for pr in zip(ai.tolist(), aj.tolist()):
        if pr not in S and pr not in C:
            C.add(pr)
            changed = True
    return changed


def _contact_multipliers(P, potential, alpha1, reference, sensed, contacts, lo, hi, rtol,
                         backend):
    """The multipliers nu_k of the cut-off pairs and their margin in [lo, hi] (see
    :func:`_multipliers`), from grad Phi_S at ``P``."""
    r, Jh, e, ci, cj = _constraints(P, contacts)
    t = phm.evaluate_phi(P, potential, alpha1, reference, pairs=pair_arrays(sensed),
                      hessian=False, backend=backend)
    return _multipliers(Jh, t.gradient, lo, hi, t.tolerance(rtol))


def _release_contact(S, C, contacts, nu, lo, hi, J) -> None:
    """Release the most violating contact to the side its multiplier pushes it to."""
    viol = np.maximum(lo - nu, nu - hi)
    k = int(np.argmax(viol))
    pr = contacts[k]
    C.discard(pr)
    if nu[k] > hi and J > 0 or nu[k] < lo and J < 0:
        S.add(pr)          # pulled in further than the cut-off force can push out
    # else: the formation pulls it away; it leaves unsensed


def _converged_solution(P, sensed, contacts, nu, J, margin, res, tol, iterations, rounds,
                        spec) -> CutoffSolution:
    """The :class:`CutoffSolution` of a consistent active set (``proofs/formation.md`` s. 6)."""
    scale = abs(J) if abs(J) > 0 else 1.0
    contacts_out = [{"i": int(a), "j": int(b), "nu": float(v), "lambda": float(v / J)
                     if J else math.nan} for (a, b), v in zip(contacts, nu)]
    return CutoffSolution(
        phm.CONVERGED,
        f"rest point with {len(contacts)} pair(s) on the cut-off: KKT residual "
        f"{res:.3g} <= {tol:.3g} after {iterations} Newton step(s), {rounds} active-set "
        f"round(s)", P.copy(), sensed, contacts_out, nu, J,
        margin / scale if len(contacts) else math.inf, res, tol, iterations, rounds, spec)
