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
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from ..model import symbolic as sym
from ..params import PotentialParams, require_section

__all__ = ["AuditResult", "audit_equations", "neg_grad", "max_rel_error", "MATCH_RTOL"]

#: |a - b| within this of eq. 7's term size is "the same expression" (~4500 ulps; docs/pair.md).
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
        the samples (see :func:`max_rel_error`).
    n_samples : int
    """

    eq6_matches_eq7: bool
    corrected_matches_eq7: bool
    attractive_term_sign: str
    repulsive_term_sign: str
    eq6_max_rel_error: float
    corrected_max_rel_error: float
    n_samples: int


@functools.cache
def neg_grad(potential_fn: ca.Function) -> ca.Function:
    """The negative gradient of a pair potential, as a CasADi Function (built once per Function).

    Parameters
    ----------
    potential_fn : casadi.Function
        (d, potential) -> u: the energy of a relative position d (2,) under the parameters
        [c_a, l_a, c_r, l_r] (:mod:`cno_analysis.model.symbolic`).

    Returns
    -------
    casadi.Function
        ``neg_grad_<name>``: (d, potential) -> f = -grad_d u.

    Raises
    ------
    RuntimeError
        ``potential_fn`` does not take (2,) and (4,) inputs (CasADi's error).

    Examples
    --------
    >>> from cno_analysis.model import symbolic as sym
    >>> neg_grad(sym.pair_potential()).name()
    'neg_grad_pair_potential'
    """
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    g = -ca.gradient(potential_fn(d, theta), d)
    return ca.Function(f"neg_grad_{potential_fn.name()}", [d, theta], [g], ["d", "potential"], ["f"])


@functools.cache
def _negated(fn: ca.Function) -> ca.Function:
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    return ca.Function(f"minus_{fn.name()}", [d, theta], [-fn(d, theta)], ["d", "potential"], ["f"])


def max_rel_error(a_fn: ca.Function, b_fn: ca.Function, points: ArrayLike,
                  thetas: ArrayLike) -> float:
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

    Parameters
    ----------
    a_fn, b_fn : casadi.Function
        (d, potential) -> f, compared; ``b_fn`` is the reference (eq. 7).
    points : array_like, shape (M, 2)
        Relative positions d.
    thetas : array_like, shape (K, 4)
        Parameter sets [c_a, l_a, c_r, l_r].

    Returns
    -------
    float
        The largest relative difference over the M K samples (inf or NaN where it overflows).

    Raises
    ------
    ValueError
        ``points`` or ``thetas`` do not reshape to (M, 2) or (K, 4).

    Examples
    --------
    >>> from cno_analysis.model import symbolic as sym
    >>> eq7 = sym.pair_force_eq7_printed()
    >>> d, theta = [[0.3, 0.4]], [[1.0, 1.0, 1.0, 0.1]]
    >>> max_rel_error(neg_grad(sym.pair_potential()), eq7, d, theta) <= MATCH_RTOL
    True
    >>> round(max_rel_error(neg_grad(sym.pair_potential_eq6_printed()), eq7, d, theta), 3)
    1.026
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
    with np.errstate(all="ignore"):   # overflow gives inf/nan, which the gate reports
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
    eq6 = neg_grad(sym.pair_potential_eq6_printed())
    eq7 = sym.pair_force_eq7_printed()
    corrected = neg_grad(sym.pair_potential())

    eq6_err = max_rel_error(eq6, eq7, points, thetas)
    corr_err = max_rel_error(corrected, eq7, points, thetas)

    def term_sign(switch_off: int) -> str:
        # Zero one strength (c_a is index 0, c_r index 2) to isolate the other term.
        only = [list(t) for t in thetas]
        for t in only:
            t[switch_off] = 0.0
        same = max_rel_error(eq6, eq7, points, only)
        flipped = max_rel_error(_negated(eq6), eq7, points, only)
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
