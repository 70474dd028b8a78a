"""Two robots under the pair potential: equilibrium spacing, its stability, and Theorem 1.

The pair energy (eq. 6-7, repulsive sign as in eq. 7) is u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a}.
Its non-trivial stationary distance solves u'(r) = 0, r > 0, which has the closed form
(derivation in ``proofs/theorem1.md``)::

    r*^2 = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r),

existing iff r*^2 > 0. At r*, the Hessian of u(|p|) for p in R^2 has the radial eigenvalue
u''(r*) = 4 r*^2 E (1/l_r - 1/l_a), E = (c_a/l_a) e^{-r*^2/l_a}, and the tangential eigenvalue
u'(r*)/r* = 0 (rotating the pair costs nothing). So the equilibrium is a stable ring of minima iff
l_a > l_r and c_r l_a > c_a l_r; Theorem 1's printed condition is equivalent (the exponent l_a/l_r
is positive and changes nothing).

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

from .model import numeric as num
from .model import symbolic as sym
from .params import Params, PotentialParams, require_params, require_section
from .status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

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


def _normal(x: float) -> bool:
    return sys.float_info.min <= abs(x) < math.inf


def _log_ratio(c_a: float, l_a: float, c_r: float, l_r: float) -> float:
    """ln(c_r l_a / (c_a l_r)); as a sum of logarithms where a product or the quotient would
    overflow or underflow (parameters near the ends of the float range)."""
    num, den = c_r * l_a, c_a * l_r
    if _normal(num) and _normal(den) and _normal(num / den):
        return math.log(num / den)
    return (math.log(c_r) - math.log(c_a)) + (math.log(l_a) - math.log(l_r))


def closed_form_spacing(potential: PotentialParams) -> float | None:
    """r* from the closed form, or ``None`` when u'(r) = 0 has no root r > 0.

    r*^2 = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r), the stationary distance of the pair
    energy u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a} whose negative gradient is (eq. 7)
    (derivation in ``proofs/theorem1.md``).

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section (``params.potential``).

    Returns
    -------
    float or None
        r* > 0, or ``None`` when r*^2 <= 0 (no equilibrium distance).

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
    log_ratio = _log_ratio(c_a, l_a, c_r, l_r)
    scale = l_a * l_r
    if _normal(scale):
        r2 = scale * log_ratio / (l_a - l_r)
        if _normal(r2) or r2 <= 0:
            return math.sqrt(r2) if r2 > 0 else None
    # l_a l_r or r*^2 overflows or underflows: r* = sqrt(|K|) sqrt(|L|) with
    # K = l_a l_r / (l_a - l_r) = 1 / (1/l_r - 1/l_a) formed as a ratio
    if l_a >= l_r:
        k = l_r / (1.0 - l_r / l_a)
    else:
        k = l_a / (l_a / l_r - 1.0)
    if k == 0 or log_ratio == 0 or (k > 0) != (log_ratio > 0):
        return None
    return math.sqrt(abs(k)) * math.sqrt(abs(log_ratio))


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


def pair_hessian(r: float, potential: PotentialParams) -> np.ndarray:
    """Hessian of the pair energy u(|p|) at p = (r, 0): minus the pair-force Jacobian (eq. 7).

    Parameters
    ----------
    r : float
        Distance of the pair, > 0.
    potential : PotentialParams
        The ``[potential]`` section.

    Returns
    -------
    ndarray, shape (2, 2)
        diag(u''(r), u'(r)/r): radial and tangential curvature.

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
    _, jac = num.pair_force_batch([[r, 0.0]], potential)
    return -jac[0]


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
        Radial Hessian eigenvalue > 0 at r* (the tangential one is exactly 0).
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

    def to_dict(self) -> dict:
        return {
            "exists": self.exists,
            "spacing": self.spacing,
            "stable": self.stable,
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
    hess = pair_hessian(spacing, potential)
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
        stable=radial > 0,
        hessian_eigenvalues=[radial, tangential],
        sensed_at_equilibrium=spacing < s_d,
        cutoff_force_jump=jump,
        max_force=_max_force(potential),
        equilibrium_energy=float(u[0]),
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
    """The ``pair`` section of ``check`` (CONTRACT.md s. 2): r* two ways, its stability, its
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
        checks.append(Check(
            "pair.equilibrium", PASS if p.stable else FAIL,
            f"r* = {p.spacing:.6g}; Hessian eigenvalues radial {radial:.6g}, tangential "
            f"{tangential:.3g} (rotation of the pair, neutral); "
            + ("stable" if p.stable else "unstable: a maximum of the pair energy")))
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
    """The ``theorem1`` section of ``check`` (CONTRACT.md s. 2): :func:`theorem1`.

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
