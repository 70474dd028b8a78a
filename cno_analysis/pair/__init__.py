"""Two robots under the pair potential: equilibrium spacing, its stability, and Theorem 1.

The pair energy (eq. 6-7, repulsive sign as in eq. 7) is u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a}.
Its non-trivial stationary distance solves u'(r) = 0, r > 0, which has the closed form
(derivation in ``proofs/theorem1.md``)::

    r*^2 = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r),

existing iff r*^2 > 0. At r*, the Hessian of u(|p|) for p in R^2 has the radial eigenvalue
u''(r*) = 4 r*^2 E (1/l_r - 1/l_a), E = (c_a/l_a) e^{-r*^2/l_a}, and the tangential eigenvalue
u'(r*)/r* = 0 (rotating the pair costs nothing). So the equilibrium is a stable ring of minima iff
l_a > l_r and c_r l_a > c_a l_r; Theorem 1's printed condition is equivalent (the exponent l_a/l_r
is positive and changes nothing). Numerically, u''(r*) is evaluated on the potential rescaled by
powers of two (exact; l ~ 1e-300 or 1e300 no longer overflow its intermediates) and its sign
counts only beyond an error bound; below it the stability is "unresolved" (``inconclusive``).

The closed form is the reference; the toolkit's figure is the CasADi rootfinder on the symbolic
gradient, started from a sign-change bracket found on a grid, never from the closed form.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import sys
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model import numeric as num
from ..model import symbolic as sym
from ..params import Params, PotentialParams, require_params, require_section
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

__all__ = [
    "SPACING_RTOL",
    "PairAnalysis",
    "Theorem1Result",
    "closed_form_spacing",
    "rootfinder_spacing",
    "pair_hessian",
    "analyse_pair",
    "theorem1",
    "check_section",
    "theorem1_check_section",
]

#: Required agreement between the closed form and the rootfinder (issue 2: 1e-9 relative).
SPACING_RTOL = 1e-9
#: Newton stops at a rescaled |u'(r)/r| below this times max(c/l): ~100 ulps of the terms' size.
ROOT_ABSTOL = 1e-14


def _log_ratio(c_a: float, l_a: float, c_r: float, l_r: float) -> float:
    """ln(c_r l_a / (c_a l_r)) to a few ulps of its own size, for every positive finite double.

    Floats are dyadic rationals, so q = c_r l_a / (c_a l_r) = N / D is formed exactly in
    integers: no product over- or underflows and no ratio is rounded before the logarithm. For
    q in [1/2, 2], ln q = log1p((N - D) / D), where the int division is correctly rounded, so
    even q = 1 + 2^-52 keeps every digit (ln of the rounded ratio, or a sum of four logarithms of
    size ~1 each, keeps none of them there). Elsewhere |ln q| > ln 2 has no cancellation:
    ln(N / D) while the ratio is a normal double, else e ln 2 + ln(m) with q = m 2^e.
    """
    num_, den_ = 1, 1
    for x, into_num in ((c_r, True), (l_a, True), (c_a, False), (l_r, False)):
        a, b = float(x).as_integer_ratio()
        if into_num:
            num_, den_ = num_ * a, den_ * b
        else:
            num_, den_ = num_ * b, den_ * a
    if den_ <= 2 * num_ and num_ <= 2 * den_:
        return math.log1p((num_ - den_) / den_)
    e = num_.bit_length() - den_.bit_length()     # q = m 2^e, m in (1/2, 2)
    if abs(e) < 1000:                             # N / D is a normal double
        return math.log(num_ / den_)
    m = num_ / (den_ << e) if e > 0 else (num_ << -e) / den_
    return e * math.log(2.0) + math.log(m)


def closed_form_spacing(potential: PotentialParams) -> float | None:
    """r* from the closed form, or ``None`` when u'(r) = 0 has no root r > 0.

    r*^2 = ln(c_r l_a / (c_a l_r)) / (1/l_r - 1/l_a)
         = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r),
    the stationary distance of the pair energy u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a} whose
    negative gradient is (eq. 7) (derivation in ``proofs/theorem1.md``), evaluated to a few ulps
    over the whole positive float range (``tests/test_extreme_pair.py``, 60-digit decimal).

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section (``params.potential``).

    Returns
    -------
    float or None
        r* > 0, or ``None`` when r*^2 <= 0 (no equilibrium distance) or l_a = l_r (u' is then
        a multiple of r e^{-r^2/l}: no isolated root).

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> round(closed_form_spacing(DEFAULT.potential), 6)
    0.505809
    >>> closed_form_spacing(DEFAULT.replace(potential={"c_r": 0.05}).potential) is None
    True
    """
    require_section(potential, "potential")
    c_a, l_a, c_r, l_r = sym.potential_vector(potential)
    if l_a == l_r:
        return None
    log_ratio = _log_ratio(c_a, l_a, c_r, l_r)
    # 1/l_r - 1/l_a = +-(big - small) / (big small): the sign of r*^2 is that of
    # (l_a - l_r) ln q; its size small * big / (big - small) is formed as small * t with
    # t = big / (big - small) in [1, 2^53]: big - small is exact when the two are within a
    # factor 2 (Sterbenz) and cannot cancel otherwise, and no l_a l_r is formed to overflow
    big, small = max(l_a, l_r), min(l_a, l_r)
    if (l_a > l_r) != (log_ratio > 0) or log_ratio == 0:
        return None
    t = big / (big - small)
    # square roots first: r*^2 itself may leave the float range (r* ~ 1e164 or 1e-170 does not)
    return math.sqrt(abs(log_ratio)) * math.sqrt(small) * math.sqrt(t)


@dataclass(frozen=True)
class RootResult:
    """Outcome of the rootfinder: ``status`` is ``"found"``, ``"none"`` (no sign change of u'/r
    on (0, r_max]) or ``"failed"`` (the solver did not converge)."""

    status: str
    spacing: float | None
    residual: float | None
    message: str


@functools.lru_cache(maxsize=4)
def _unit_grid(n: int) -> np.ndarray:
    """n points log-spaced on [1e-7, 1] (scaled by r_max per call: geomspace per call cost
    ~0.2 ms a point in a sweep)."""
    g = np.geomspace(1e-7, 1.0, n)
    g.setflags(write=False)
    return g


def _bracket(potential, r_max: float, n_grid: int = 4000) -> tuple[float, float] | None:
    # g(r) = u'(r)/r is continuous on (0, inf) and has the same roots as u' there; in s = r^2 it is
    # a difference of two exponentials, so it has at most one root and a grid cannot skip a pair.
    r = r_max * _unit_grid(n_grid)
    _, du, _ = num.radial(r, potential)
    g = du / r
    idx = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]
    if idx.size == 0:
        return None
    i = int(idx[0])
    return float(r[i]), float(r[i + 1])


@functools.cache
def _residual() -> ca.Function:
    """g(log r; theta, l_max, scale) = u'(r)/r e^{r^2/l_max} / scale, built once per process:
    the potential is an input, not constants folded into a Function built per call (which cost
    ~1 ms), and so is the scale max(c_a/l_a, c_r/l_r), so that one absolute tolerance on g
    serves every potential and the Newton solver is built once."""
    r = ca.SX.sym("r")
    theta = ca.SX.sym("potential", 4)
    l_max = ca.SX.sym("l_max")
    scale = ca.SX.sym("scale")
    _, du, _ = sym.radial_profile()(r, theta)
    # Solve in s = log r so Newton cannot step to r <= 0, and rescale by the slower Gaussian
    # e^{-r^2/max(l)} so the residual stays O(c/l) however far out r* lies.
    s = ca.SX.sym("s")
    g = ca.substitute(du / r * ca.exp(r ** 2 / l_max) / scale, r, ca.exp(s))
    return ca.Function("radial_gradient_residual", [s, ca.vertcat(theta, l_max, scale)], [g],
                       ["log_r", "potential_l_max_scale"], ["g"])


@functools.cache
def _solver() -> ca.Function:
    # |g| <= ROOT_ABSTOL on the scaled residual: |u'(r)/r e^{r^2/l_max}| <= ROOT_ABSTOL scale
    return ca.rootfinder("pair_spacing", "newton", _residual(),
                         {"abstol": ROOT_ABSTOL, "max_iter": 100, "error_on_fail": False})


#: CasADi Functions keep one evaluation memory: calls from two threads must not interleave.
_SOLVER_LOCK = threading.Lock()


def rootfinder_spacing(potential: PotentialParams) -> RootResult:
    """r* by CasADi's Newton rootfinder on the symbolic radial gradient u'(r)/r (eq. 7).

    The search range is r^2 <= 700 max(l_a, l_r): beyond it both Gaussians are below e^{-700}, at
    the edge of double-precision underflow, and u' has no sign left to change. Newton starts
    in a sign-change bracket found on a grid, never from the closed form.

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section.

    Returns
    -------
    RootResult
        ``status`` ``"found"`` (with ``spacing`` and the ``residual``), ``"none"`` (no sign
        change: no equilibrium) or ``"failed"`` (Newton did not converge in the bracket).

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> r = rootfinder_spacing(DEFAULT.potential)
    >>> r.status, round(r.spacing, 6)
    ('found', 0.505809)
    """
    require_section(potential, "potential")
    theta = num.theta(potential)
    r_max = math.sqrt(700.0 * max(potential.l_a, potential.l_r))
    bracket = _bracket(potential, r_max)
    if bracket is None:
        return RootResult("none", None, None, f"u'(r)/r has no sign change on (0, {r_max:.3g}]")
    l_max = max(potential.l_a, potential.l_r)
    scale = max(potential.c_a / potential.l_a, potential.c_r / potential.l_r)
    p = np.append(theta, [l_max, scale])
    s0 = math.log(0.5 * (bracket[0] + bracket[1]))
    with _SOLVER_LOCK:
        solver = _solver()
        s_star = float(solver(s0, p))
        stats = solver.stats()
        res = abs(float(_residual()(s_star, p))) * scale
    ok = stats.get("success", False)
    r_star = math.exp(s_star)
    inside = bracket[0] * 0.5 <= r_star <= bracket[1] * 2.0
    if not ok or not math.isfinite(r_star) or not inside:
        return RootResult("failed", None, res,
                          f"Newton did not converge inside the bracket {bracket} "
                          f"(return status {stats.get('return_status')})")
    return RootResult("found", r_star, res, "converged")


def _binary_scales(potential) -> tuple[int, int]:
    """(j, m) with C = 2^j ~ sqrt(c_a c_r) and L = 4^m ~ sqrt(l_a l_r): powers of two, so that
    dividing strengths by C, lengths l by L and r by sqrt(L) = 2^m is exact."""
    c_a, l_a, c_r, l_r = sym.potential_vector(potential)
    j = (math.frexp(c_a)[1] + math.frexp(c_r)[1]) // 2
    m = (math.frexp(l_a)[1] + math.frexp(l_r)[1]) // 4
    return j, m


@dataclass(frozen=True)
class _ScaledHessian:
    """The pair Hessian at p = (r, 0) evaluated on the rescaled potential (see
    :func:`_scaled_hessian`): the true one is ``hessian * 2^exponent``."""

    hessian: np.ndarray        # of u_s at r_s: diag(u_s'', u_s'/r_s)
    term_scale: float          # S_s >= the sum of |every term| that u_s'' adds up
    rho: float                 # r^2 / min(l_a, l_r), scale-free
    exponent: int              # log2(C / L)
    exact: bool                # the rescaling was exact (no parameter left the normal range)


def _scaled_hessian(r: float, potential) -> _ScaledHessian:
    """Hessian of u(|p|) at |p| = r on a potential rescaled to O(1) prefactors.

    With C = 2^j, L = 4^m (:func:`_binary_scales`), u(r; c, l) = C u(r / 2^m; c / C, l / L), so
    the Hessian is (C / L) times that of the rescaled u at r / 2^m, exactly: the exponentials
    e^{-r^2/l} are unchanged and only the prefactors c/l, c r^2/l^2 move, which at l ~ 1e-300 or
    1e300 overflow or underflow as they stand (u'' came out NaN or -2e-313 where it is
    +1.3e301 or +1.3e-299). The CasADi model evaluates it (``pair_force``: minus its Jacobian),
    also with c_a = 0 and with c_r = 0 to size the two terms: u_x'' and u_x'/r (x = rep, att)
    are minus the diagonal of those Jacobians, and with u_x'' = E_x (4 r^2/l_x - 2),
    u_x'/r = -2 E_x, S = sum_x |u_x''| + 2 |u_x'/r| >= sum_x E_x (2 + 4 r^2/l_x), the size of
    the terms u'' is the difference of.
    """
    j, m = _binary_scales(potential)
    c_a, l_a, c_r, l_r = sym.potential_vector(potential)
    try:
        scaled = [math.ldexp(c_a, -j), math.ldexp(l_a, -2 * m), math.ldexp(c_r, -j),
                  math.ldexp(l_r, -2 * m)]
        r_s = math.ldexp(r, -m)
    except OverflowError:       # c_r / c_a ~ 1e630: no common scale keeps both in range
        nan2 = np.full((2, 2), math.nan)
        return _ScaledHessian(nan2, math.nan, math.nan, j - 2 * m, False)
    exact = all(math.ldexp(v, k) == x for v, k, x in zip(
        scaled + [r_s], [j, 2 * m, j, 2 * m, m], [c_a, l_a, c_r, l_r, r]))
    pot = dataclasses.replace(potential, c_a=scaled[0], l_a=scaled[1], c_r=scaled[2],
                              l_r=scaled[3])
    d = [[r_s, 0.0]]
    with np.errstate(all="ignore"):   # a non-finite value is judged by the caller
        hess = -num.pair_force_batch(d, pot)[1][0]
        rep = -num.pair_force_batch(d, dataclasses.replace(pot, c_a=0.0))[1][0]
        att = -num.pair_force_batch(d, dataclasses.replace(pot, c_r=0.0))[1][0]
        S = float(abs(rep[0, 0]) + abs(att[0, 0]) + 2.0 * (abs(rep[1, 1]) + abs(att[1, 1])))
        rho = r_s * r_s / min(scaled[1], scaled[3])
    return _ScaledHessian(hess, S, float(rho), j - 2 * m, exact)


def pair_hessian(r: float, potential: PotentialParams) -> np.ndarray:
    """Hessian of the pair energy u(|p|) at p = (r, 0): minus the pair-force Jacobian (eq. 7).

    Evaluated on the potential rescaled by powers of two and scaled back exactly (see
    :func:`_scaled_hessian`), so l_a, l_r ~ 1e-300 or 1e300 do not overflow its intermediates.

    Parameters
    ----------
    r : float
        Distance of the pair, > 0.
    potential : PotentialParams
        The ``[potential]`` section.

    Returns
    -------
    ndarray, shape (2, 2)
        diag(u''(r), u'(r)/r): radial and tangential curvature (+-inf where the value itself
        exceeds the float range, NaN where no exact rescaling exists).

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> H = pair_hessian(closed_form_spacing(DEFAULT.potential), DEFAULT.potential)
    >>> H.shape, bool(H[0, 0] > 0), bool(abs(H[1, 1]) < 1e-12)  # stable radially, neutral across
    ((2, 2), True, True)
    """
    require_section(potential, "potential")
    h = _scaled_hessian(r, potential)
    with np.errstate(over="ignore", under="ignore"):  # the true value may leave the range
        return np.ldexp(h.hessian, h.exponent)


#: Relative error bound of the closed-form r*: ln q carries <= ~2 eps (a rounded ratio or
#: difference, then log or log1p), its square root half that, t and the three square roots and
#: two products ~3.5 eps more; measured <= 2.7 eps against 60-digit decimal on 30000 sets over
#: 1e-300..1e300 and near-degenerate ones (tests/test_extreme_pair.py asserts this bound).
CLOSED_FORM_RTOL = 8 * sys.float_info.epsilon


def _radial_stability(h: _ScaledHessian, r_rel_error: float | None) -> tuple[str, str]:
    """``("strict_minimum" | "maximum" | "unresolved", why)`` from the sign of u''(r*).

    The sign counts only where |u''| exceeds its error bound 2 (1 + rho)(delta + 8 eps) S,
    rho = r^2 / min(l), S the term scale of :func:`_scaled_hessian`, delta the relative error
    of r (the rootfinder's distance to the closed form plus CLOSED_FORM_RTOL): rounding in the
    model's u'' is <= (16 + 4 rho) eps S (about ten operations, and e^{-r^2/l} inherits the
    argument's error rho eps), and moving r by delta r moves u'' by <= (2 rho + 2) delta S
    (|u_x'''| <= E_x (r / l_x)(12 + 8 r^2 / l_x)); the bound is their sum, majorised. A
    non-finite u'', an inexact rescaling or no closed form to bound delta is "unresolved".
    """
    rad = float(h.hessian[0, 0])
    if not h.exact:
        return "unresolved", ("the potential has no exact common scale (a strength or length "
                              "ratio beyond the float range)")
    if r_rel_error is None or not math.isfinite(r_rel_error):
        return "unresolved", "no closed-form r* bounds the error of r*"
    if not (math.isfinite(rad) and math.isfinite(h.term_scale) and math.isfinite(h.rho)):
        return "unresolved", "u''(r*) is not finite in floating point"
    delta = r_rel_error + CLOSED_FORM_RTOL
    tol = 2.0 * (1.0 + h.rho) * (delta + 8 * sys.float_info.epsilon) * h.term_scale
    if abs(rad) <= tol:
        return "unresolved", (f"|u''(r*)| = {abs(rad):.3g} is within its error bound {tol:.3g} "
                              "(rescaled units: the terms of u'' cancel)")
    return ("strict_minimum" if rad > 0 else "maximum"), (
        f"|u''(r*)| exceeds its error bound by a factor {abs(rad) / tol:.3g}"
        if tol > 0 else "u''(r*) is exact")


@dataclass(frozen=True)
class PairAnalysis:
    """Everything known about two robots under the pair potential.

    Attributes
    ----------
    exists : bool
        u'(r) = 0 has a root r* > 0.
    spacing : float or None
        r* from the rootfinder (``None`` when no equilibrium exists).
    closed_form_spacing : float or None
    spacing_rel_error : float or None
        |rootfinder - closed form| / closed form.
    rootfinder_status : str
    stable : bool
        ``stability == "strict_minimum"``: the radial Hessian eigenvalue u''(r*) is > 0 beyond
        its error bound (the tangential one is exactly 0).
    hessian_eigenvalues : list[float] or None
        [radial, tangential] of the 2x2 Hessian of u(|p|) at |p| = r*.
    sensed_at_equilibrium : bool
        r* < s_d: a neighbour at the equilibrium distance is sensed at all.
    cutoff_force_jump : float
        |f| just inside s_d (0 when s_d is infinite): the force drops to 0 outside.
    max_force : float
        Largest |f| over r, for scale.
    equilibrium_energy : float or None
        u(r*).
    stability : str
        ``"strict_minimum"``, ``"maximum"`` (u''(r*) < 0), ``"unresolved"`` (u''(r*) not finite
        or within its error bound of 0, see :func:`_radial_stability`) or ``"none"`` (no r*).
    stability_evidence : str
        Why.
    """

    exists: bool
    spacing: float | None
    closed_form_spacing: float | None
    spacing_rel_error: float | None
    rootfinder_status: str
    rootfinder_message: str
    stable: bool
    hessian_eigenvalues: list[float] | None
    sensed_at_equilibrium: bool
    cutoff_force_jump: float
    max_force: float
    equilibrium_energy: float | None
    stability: str = "none"
    stability_evidence: str = ""

    def to_dict(self) -> dict:
        return {
            "exists": self.exists,
            "spacing": self.spacing,
            "stable": self.stable,
            "stability": self.stability,
            "hessian_eigenvalues": self.hessian_eigenvalues,
            "sensed_at_equilibrium": self.sensed_at_equilibrium,
            "closed_form_spacing": self.closed_form_spacing,
            "spacing_rel_error": self.spacing_rel_error,
            "rootfinder_status": self.rootfinder_status,
            "cutoff_force_jump": self.cutoff_force_jump,
            "max_force": self.max_force,
            "equilibrium_energy": self.equilibrium_energy,
        }


def _max_force(potential) -> float:
    r = np.geomspace(1e-4, 10.0 * math.sqrt(max(potential.l_a, potential.l_r)), 4000)
    _, du, _ = num.radial(r, potential)
    return float(np.max(np.abs(du)))


#: analyse_pair's last results, keyed by the exact bits of the potential: check's ``pair`` and
#: ``theorem1`` sections both need the pair analysis of one parameter set (a sweep point).
_RECENT: collections.OrderedDict = collections.OrderedDict()
_RECENT_SIZE = 8
_RECENT_LOCK = threading.Lock()


def _potential_key(potential) -> tuple:
    return tuple(float(getattr(potential, f)).hex()
                 for f in ("c_a", "l_a", "c_r", "l_r", "sensing_distance"))


def analyse_pair(potential: PotentialParams) -> PairAnalysis:
    """Equilibrium spacing, Hessian and sensing of two robots (eq. 6-7, Theorem 1).

    A deterministic function of the potential; the last few results are kept (per process,
    keyed by the exact bits of its five numbers) and returned as copies.

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section (``params.potential``), ``sensing_distance`` included.

    Returns
    -------
    PairAnalysis
        ``exists`` / ``spacing`` from :func:`rootfinder_spacing`, checked against
        :func:`closed_form_spacing` (``spacing_rel_error``); ``stable`` from
        :func:`pair_hessian`; ``sensed_at_equilibrium`` is r* < s_d.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (a whole
        ``Params`` included: pass ``params.potential``).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> a = analyse_pair(DEFAULT.potential)                   # Fig. 5 parameters
    >>> round(a.spacing, 6), a.stable, a.sensed_at_equilibrium
    (0.505809, True, True)
    """
    require_section(potential, "potential")
    key = _potential_key(potential)
    with _RECENT_LOCK:
        hit = _RECENT.get(key)
    if hit is None:
        hit = _analyse_pair(potential)
        with _RECENT_LOCK:
            _RECENT[key] = hit
            while len(_RECENT) > _RECENT_SIZE:
                _RECENT.popitem(last=False)
    # a fresh list: the cached result stays what was computed whatever a caller does with it
    eig = None if hit.hessian_eigenvalues is None else list(hit.hessian_eigenvalues)
    return dataclasses.replace(hit, hessian_eigenvalues=eig)


def _analyse_pair(potential) -> PairAnalysis:
    closed = closed_form_spacing(potential)
    root = rootfinder_spacing(potential)
    s_d = potential.sensing_distance
    jump = 0.0
    if math.isfinite(s_d):
        _, du, _ = num.radial(np.array([s_d]), potential)
        jump = float(abs(du[0]))
    spacing = root.spacing
    rel = None
    if spacing is not None and closed is not None:
        rel = abs(spacing - closed) / closed
    if spacing is None:
        return PairAnalysis(False, None, closed, rel, root.status, root.message, False, None,
                            False, jump, _max_force(potential), None)
    scaled = _scaled_hessian(spacing, potential)
    stability, why = _radial_stability(scaled, rel)
    with np.errstate(over="ignore", under="ignore"):  # the true value may leave the range
        hess = np.ldexp(scaled.hessian, scaled.exponent)
    radial = float(hess[0, 0])       # along p = (r, 0)
    tangential = float(hess[1, 1])   # across it; off-diagonals vanish by symmetry
    u, _, _ = num.radial(np.array([spacing]), potential)
    return PairAnalysis(
        exists=True,
        spacing=spacing,
        closed_form_spacing=closed,
        spacing_rel_error=rel,
        rootfinder_status=root.status,
        rootfinder_message=root.message,
        stable=stability == "strict_minimum",
        hessian_eigenvalues=[radial, tangential],
        sensed_at_equilibrium=spacing < s_d,
        cutoff_force_jump=jump,
        max_force=_max_force(potential),
        equilibrium_energy=float(u[0]),
        stability=stability,
        stability_evidence=why,
    )


@dataclass(frozen=True)
class Theorem1Result:
    """Theorem 1's printed condition against the derived one.

    ``printed``: l_a > l_r and (c_r l_a / (c_a l_r))^(l_a/l_r) > 1, evaluated as
    (l_a/l_r) ln(c_r l_a/(c_a l_r)) > 0 (the same inequality, immune to overflow).
    ``derived``: a pair equilibrium exists and is stable, l_a > l_r and c_r l_a > c_a l_r.
    ``claim_holds_for_pair``: derived and sensed (r* < s_d); the theorem omits the cut-off.
    """

    printed: bool
    derived: bool
    sensed: bool

    @property
    def claim_holds_for_pair(self) -> bool:
        return self.derived and self.sensed

    def to_dict(self) -> dict:
        return {
            "printed": self.printed,
            "derived": self.derived,
            "equivalent": "proved: x^(l_a/l_r) > 1 <=> ln x > 0 since l_a/l_r > 0 (proofs/theorem1.md)",
            "sensed_at_equilibrium": self.sensed,
            "claim_holds_for_pair": self.claim_holds_for_pair,
            "caveats": [
                "the condition ignores the sensing cut-off: a neighbour at r* is felt only if r* < s_d",
                "with more than one neighbour the distances are not r*: they follow the N-robot "
                "equilibrium of (eq. 10) (see the formation section)",
            ],
        }


def theorem1(potential: PotentialParams, pair: PairAnalysis | None = None) -> Theorem1Result:
    """Evaluate Theorem 1's printed condition and the exact condition derived from u.

    Printed: l_a > l_r and (c_r l_a / (c_a l_r))^(l_a/l_r) > 1; derived: the pair equilibrium
    of :func:`analyse_pair` exists and is stable (l_a > l_r and c_r l_a > c_a l_r).

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section.
    pair : PairAnalysis, optional
        :func:`analyse_pair` of the same section, when the caller has it already.

    Returns
    -------
    Theorem1Result
        ``printed``, ``derived``, ``sensed`` (r* < s_d: the theorem ignores the cut-off).

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> theorem1(DEFAULT.potential)
    Theorem1Result(printed=True, derived=True, sensed=True)
    >>> theorem1(DEFAULT.replace(potential={"l_r": 2.0, "l_a": 1.0}).potential).derived
    False
    """
    require_section(potential, "potential")
    c_a, l_a, c_r, l_r = sym.potential_vector(potential)
    # (l_a / l_r) ln(c_r l_a / (c_a l_r)) > 0 with l_a / l_r > 0: the sign of the logarithm
    printed = l_a > l_r and _log_ratio(c_a, l_a, c_r, l_r) > 0
    pair = pair or analyse_pair(potential)
    return Theorem1Result(printed=printed, derived=pair.exists and pair.stable,
                          sensed=pair.sensed_at_equilibrium)


def check_section(params: Params) -> CheckSection:
    """The ``pair`` section of ``check`` (docs/interface.md s. 2): r* two ways, its stability, its
    sensing (eq. 6-7).

    Parameters
    ----------
    params : Params
        A whole parameter set; the analysis reads ``params.potential``.

    Returns
    -------
    CheckSection
        Key ``"pair"``: the section's JSON data and its checks (docs/interface.md s. 2).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [(c.name, c.status) for c in check_section(DEFAULT).checks]
    [('pair.rootfinder', 'pass'), ('pair.equilibrium', 'pass'), ('pair.sensed', 'pass')]
    """
    params = require_params(params)
    p = analyse_pair(params.potential)
    checks = []
    if p.rootfinder_status == "failed":
        checks.append(Check("pair.rootfinder", INCONCLUSIVE, p.rootfinder_message))
        return CheckSection("pair", p.to_dict(), checks)
    if (p.closed_form_spacing is None) != (p.spacing is None):
        checks.append(Check("pair.rootfinder", INCONCLUSIVE,
                            f"closed form r* = {p.closed_form_spacing!r} but rootfinder: "
                            f"{p.rootfinder_message}; existence is undecided numerically"))
        return CheckSection("pair", p.to_dict(), checks)
    elif p.exists:
        agree = p.spacing_rel_error is not None and p.spacing_rel_error <= SPACING_RTOL
        checks.append(Check(
            "pair.rootfinder", PASS if agree else INCONCLUSIVE,
            f"CasADi rootfinder r* = {p.spacing:.12g}, closed form {p.closed_form_spacing!r}, "
            f"relative difference {p.spacing_rel_error!r} (required <= {SPACING_RTOL:g})"))
    if p.exists:
        radial, tangential = p.hessian_eigenvalues
        status, verdict = {
            "strict_minimum": (PASS, "stable"),
            "maximum": (FAIL, "unstable: a maximum of the pair energy"),
        }.get(p.stability, (INCONCLUSIVE, "stability unresolved numerically"))
        checks.append(Check(
            "pair.equilibrium", status,
            f"r* = {p.spacing:.6g}; Hessian eigenvalues radial {radial:.6g}, tangential "
            f"{tangential:.3g} (rotation of the pair, neutral); {verdict} "
            f"({p.stability_evidence})"))
        jump = (f"; the force jumps from {p.cutoff_force_jump:.3g} to 0 at s_d "
                f"({p.cutoff_force_jump / p.max_force:.2%} of the peak force)"
                if math.isfinite(params.potential.sensing_distance) else "")
        checks.append(Check(
            "pair.sensed", PASS if p.sensed_at_equilibrium else FAIL,
            f"r* = {p.spacing:.6g} {'<' if p.sensed_at_equilibrium else '>='} s_d = "
            f"{params.potential.sensing_distance:g}{jump}"))
    else:
        checks.append(Check("pair.equilibrium", FAIL,
                            "no equilibrium spacing: u'(r) = 0 has no root r > 0 "
                            f"({p.rootfinder_message})"))
    return CheckSection("pair", p.to_dict(), checks)


def theorem1_check_section(params: Params) -> CheckSection:
    """The ``theorem1`` section of ``check`` (docs/interface.md s. 2): :func:`theorem1`.

    Parameters
    ----------
    params : Params
        A whole parameter set; the analysis reads ``params.potential``.

    Returns
    -------
    CheckSection
        Key ``"theorem1"``: the section's JSON data and its checks (docs/interface.md s. 2).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [(c.name, c.status) for c in theorem1_check_section(DEFAULT).checks]
    [('theorem1.condition', 'pass')]
    """
    params = require_params(params)
    t = theorem1(params.potential)
    if t.printed != t.derived:  # proved impossible; reaching it means a numerical fault
        status, detail = INCONCLUSIVE, "printed and derived conditions disagree (numerical fault)"
    elif t.printed:
        status, detail = PASS, "l_a > l_r and c_r l_a > c_a l_r: Theorem 1's condition holds"
    else:
        status, detail = FAIL, "Theorem 1's condition fails: no stable pair spacing"
    return CheckSection("theorem1", t.to_dict(), [Check("theorem1.condition", status, detail)])
