"""Equation audit: is the force of (eq. 7) the negative gradient of the potential of (eq. 6)?

The printed eq. 6, U_i = -sum_j (c_a e^{-r^2/l_a} + c_r e^{-r^2/l_r}), is differentiated by CasADi
and compared with eq. 7 as printed. They disagree: eq. 6's negative gradient has the repulsive
term with the opposite sign (both Gaussians attract). The potential whose negative gradient *is*
eq. 7 is u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a}; the toolkit uses it. The audit decides each
term separately by switching the other term off (c_r = 0 or c_a = 0) in the same Functions, so no
formula is restated here.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model import symbolic as sym
from ..params import Params, PotentialParams, require_params, require_section
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

__all__ = ["AuditResult", "audit_equations", "check_section", "MATCH_RTOL"]

#: Agreement that counts as "the same expression": |a - b| <= MATCH_RTOL times the size of
#: eq. 7's two terms (:func:`_max_rel_error`), ~4500 ulps of it: each side is a sum of two
#: terms made of exp and products, so rounding leaves ~10 eps of the terms' size, whatever
#: their sum cancels to (2.9e-16 on the audit's own sets; tests/test_audit_extreme.py holds it
#: below 1e-14 over 1e-300..1e300 and near-degenerate sets).
MATCH_RTOL = 1e-12


@dataclass(frozen=True)
class AuditResult:
    """Outcome of the eq. 6 / eq. 7 audit.

    Attributes
    ----------
    eq6_matches_eq7 : bool
        -grad(eq. 6 as printed) equals eq. 7 as printed at every sample.
    corrected_matches_eq7 : bool
        -grad u with u = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a} equals eq. 7 at every sample.
    attractive_term_sign : str
        ``"same"`` or ``"opposite"``: eq. 6's attractive term against eq. 7's.
    repulsive_term_sign : str
        ``"same"`` or ``"opposite"``: eq. 6's repulsive term against eq. 7's.
    eq6_max_rel_error, corrected_max_rel_error : float
        Largest |difference| / (|repulsive term of eq. 7| + |attractive term of eq. 7|) over
        the samples (see :func:`_max_rel_error`).
    n_samples : int
    """

    eq6_matches_eq7: bool
    corrected_matches_eq7: bool
    attractive_term_sign: str
    repulsive_term_sign: str
    eq6_max_rel_error: float
    corrected_max_rel_error: float
    n_samples: int

    @property
    def explanation(self) -> str:
        if self.eq6_matches_eq7:
            return "eq. 7 is the negative gradient of eq. 6 as printed"
        terms = [name for name, s in (("attractive", self.attractive_term_sign),
                                      ("repulsive", self.repulsive_term_sign)) if s == "opposite"]
        return (f"-grad(eq. 6 as printed) differs from eq. 7 in the sign of the {' and '.join(terms)} "
                f"term (max relative error {self.eq6_max_rel_error:.3g}); the potential consistent "
                f"with eq. 7 is u(r) = c_r exp(-r^2/l_r) - c_a exp(-r^2/l_a)")

    def to_dict(self) -> dict:
        return {
            "eq6_matches_eq7": self.eq6_matches_eq7,
            "corrected_matches_eq7": self.corrected_matches_eq7,
            "attractive_term_sign": self.attractive_term_sign,
            "repulsive_term_sign": self.repulsive_term_sign,
            "eq6_max_rel_error": self.eq6_max_rel_error,
            "corrected_max_rel_error": self.corrected_max_rel_error,
            "n_samples": self.n_samples,
            "potential_used": "u(r) = c_r*exp(-r^2/l_r) - c_a*exp(-r^2/l_a)",
            "explanation": self.explanation,
        }


@functools.cache
def _neg_grad(potential_fn: ca.Function) -> ca.Function:
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    g = -ca.gradient(potential_fn(d, theta), d)
    return ca.Function(f"neg_grad_{potential_fn.name()}", [d, theta], [g], ["d", "potential"], ["f"])


@functools.cache
def _negated(fn: ca.Function) -> ca.Function:
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    return ca.Function(f"minus_{fn.name()}", [d, theta], [-fn(d, theta)], ["d", "potential"], ["f"])


def _max_rel_error(a_fn: ca.Function, b_fn: ca.Function, points, thetas) -> float:
    """max over all (point, parameter set) pairs of |a - b| / (|b_rep| + |b_att|).

    b_rep and b_att are the reference ``b_fn`` (eq. 7) with c_a = 0 and with c_r = 0: its
    repulsive and attractive terms (eq. 7 is linear in the two strengths, so nothing is
    restated). Relative to their sizes, not to |b| = |b_rep + b_att|: near c_r l_a = c_a l_r
    and l_r = l_a the two cancel, and |a - b| / |b| is rounding over a rounded 0 (it reported
    2.5e307 for the corrected potential, which reproduces eq. 7 exactly). Rounding of either
    side is a few eps of the terms' size, so this measure stays ~1e-16 for equal expressions
    and is ~2 |b_rep| / (|b_rep| + |b_att|) for eq. 6 as printed (its repulsive sign flipped),
    which is detectable wherever the repulsive term is not negligible against the attractive
    one. A sample where both terms underflow to 0 is compared against the smallest normal
    number instead (it can only show a difference that is not rounding). Evaluated in mapped
    calls, one per Function and parameter switch.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    thetas = np.asarray(thetas, dtype=float).reshape(-1, 4)
    D = np.tile(points.T, (1, len(thetas)))
    TH = np.repeat(thetas.T, len(points), axis=1)
    m = D.shape[1]
    a = np.asarray(a_fn.map(m)(D, TH))
    b = np.asarray(b_fn.map(m)(D, TH))
    terms = []
    for off in (0, 2):               # c_a is index 0, c_r index 2 of [c_a, l_a, c_r, l_r]
        only = TH.copy()
        only[off] = 0.0
        terms.append(np.asarray(b_fn.map(m)(D, only)))
    # hypot, not norm: |f|^2 under- or overflows for |f| ~ 1e-297 or 1e301 (the ratio came out
    # 0/0 or inf/inf on sets whose terms are representable)
    with np.errstate(all="ignore"):   # overflow gives inf/nan, which check_section reports
        scale = np.hypot(*terms[0]) + np.hypot(*terms[1])
        scale = np.maximum(scale, np.finfo(float).tiny)
        return float(np.max(np.hypot(*(a - b)) / scale))


def audit_equations(potential: PotentialParams | None = None, n_points: int = 24,
                    seed: int = 0) -> AuditResult:
    """Compare -grad(eq. 6) and -grad(u) with eq. 7 at sample points.

    Parameters
    ----------
    potential : PotentialParams, optional
        Included among the sampled parameter sets (with four fixed others).
    n_points : int
        Relative positions sampled uniformly in the square [-1.5, 1.5]^2 (away from 0).
    seed : int
        Seed of the sample points.

    Returns
    -------
    AuditResult
        ``eq6_matches_eq7`` (False: eq. 6 as printed has the repulsive term's sign flipped),
        ``corrected_matches_eq7`` (the potential the toolkit uses), the sign of each term and
        the largest relative errors.

    Raises
    ------
    ParameterError
        ``potential`` is neither ``None`` nor a :class:`~cno_analysis.params.PotentialParams`.

    Examples
    --------
    >>> r = audit_equations()
    >>> r.eq6_matches_eq7, r.corrected_matches_eq7, r.repulsive_term_sign
    (False, True, 'opposite')
    """
    if potential is not None:
        require_section(potential, "potential")
    rng = np.random.default_rng(seed)
    points = rng.uniform(-1.5, 1.5, size=(n_points, 2))
    points = points[np.linalg.norm(points, axis=1) > 0.05]
    thetas = [[1.0, 1.0, 1.0, 0.1], [2.0, 0.5, 3.0, 0.2], [0.5, 3.0, 1.5, 0.7], [1.0, 0.2, 1.0, 1.0]]
    if potential is not None:
        thetas.append(sym.potential_vector(potential))
    eq6 = _neg_grad(sym.pair_potential_eq6_printed())
    eq7 = sym.pair_force_eq7_printed()
    corrected = _neg_grad(sym.pair_potential())

    eq6_err = _max_rel_error(eq6, eq7, points, thetas)
    corr_err = _max_rel_error(corrected, eq7, points, thetas)

    def term_sign(switch_off: int) -> str:
        # Zero one strength (c_a is index 0, c_r index 2) to isolate the other term.
        only = [list(t) for t in thetas]
        for t in only:
            t[switch_off] = 0.0
        same = _max_rel_error(eq6, eq7, points, only)
        flipped = _max_rel_error(_negated(eq6), eq7, points, only)
        if same <= MATCH_RTOL:
            return "same"
        if flipped <= MATCH_RTOL:
            return "opposite"
        return "different"

    return AuditResult(
        eq6_matches_eq7=eq6_err <= MATCH_RTOL,
        corrected_matches_eq7=corr_err <= MATCH_RTOL,
        attractive_term_sign=term_sign(2),
        repulsive_term_sign=term_sign(0),
        eq6_max_rel_error=eq6_err,
        corrected_max_rel_error=corr_err,
        n_samples=len(points) * len(thetas),
    )


def check_section(params: Params) -> CheckSection:
    """The ``audit`` section of ``check`` (docs/interface.md s. 2): :func:`audit_equations`.

    Parameters
    ----------
    params : Params
        A whole parameter set; the audit samples ``params.potential`` among its sets.

    Returns
    -------
    CheckSection
        Key ``"audit"``; its one check ``audit.eq6_vs_eq7`` passes when the corrected potential
        reproduces eq. 7 (inconclusive when the comparison overflows).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [(c.name, c.status) for c in check_section(DEFAULT).checks]
    [('audit.eq6_vs_eq7', 'pass')]
    """
    params = require_params(params)
    result = audit_equations(params.potential)
    ok = result.corrected_matches_eq7
    if not (math.isfinite(result.eq6_max_rel_error)
            and math.isfinite(result.corrected_max_rel_error)):
        # e.g. c_a = c_r = 1e300: the comparison itself overflows, which proves nothing
        check = Check("audit.eq6_vs_eq7", INCONCLUSIVE,
                      "the comparison of eq. 6 and eq. 7 is not finite for this parameter set "
                      f"(max relative errors {result.eq6_max_rel_error}, "
                      f"{result.corrected_max_rel_error})")
        return CheckSection("audit", result.to_dict(), [check])
    check = Check(
        "audit.eq6_vs_eq7",
        PASS if ok else FAIL,
        result.explanation + ("; the toolkit uses that potential" if ok else
                              "; the corrected potential does NOT reproduce eq. 7"),
    )
    return CheckSection("audit", result.to_dict(), [check])
