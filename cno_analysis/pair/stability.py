"""The Hessian of the pair energy u(|p|) and the sign of its radial eigenvalue u''(r*).

At r* the Hessian is diag(u''(r*), u'(r*)/r* = 0): rotating the pair costs nothing, so the
equilibrium is a stable ring of minima iff u''(r*) > 0. u'' is evaluated on the potential
rescaled by powers of two (exact; l ~ 1e-300 or 1e300 no longer overflow its intermediates) and
its sign counts only beyond an error bound; below it the stability is "unresolved".
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass

import numpy as np

from ..model import numeric as num
from ..model import symbolic as sym
from ..params import PotentialParams, require_section
from .closed_form import CLOSED_FORM_RTOL

__all__ = ["ScaledHessian", "scaled_hessian", "pair_hessian", "radial_stability"]


def _binary_scales(potential) -> tuple[int, int]:
    """(j, m) with C = 2^j ~ sqrt(c_a c_r) and L = 4^m ~ sqrt(l_a l_r): powers of two, so that
    dividing strengths by C, lengths l by L and r by sqrt(L) = 2^m is exact."""
    c_a, l_a, c_r, l_r = sym.potential_vector(potential)
    j = (math.frexp(c_a)[1] + math.frexp(c_r)[1]) // 2
    m = (math.frexp(l_a)[1] + math.frexp(l_r)[1]) // 4
    return j, m


@dataclass(frozen=True)
class ScaledHessian:
    """The pair Hessian at p = (r, 0) evaluated on the rescaled potential (see
    :func:`scaled_hessian`): the true one is ``hessian * 2^exponent``."""

    hessian: np.ndarray        # of u_s at r_s: diag(u_s'', u_s'/r_s)
    term_scale: float          # S_s >= the sum of |every term| that u_s'' adds up
    rho: float                 # r^2 / min(l_a, l_r), scale-free
    exponent: int              # log2(C / L)
    exact: bool                # the rescaling was exact (no parameter left the normal range)


def scaled_hessian(r: float, potential) -> ScaledHessian:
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
        return ScaledHessian(nan2, math.nan, math.nan, j - 2 * m, False)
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
    return ScaledHessian(hess, S, float(rho), j - 2 * m, exact)


def pair_hessian(r: float, potential: PotentialParams) -> np.ndarray:
    """Hessian of the pair energy u(|p|) at p = (r, 0): minus the pair-force Jacobian (eq. 7).

    Evaluated on the potential rescaled by powers of two and scaled back exactly (see
    :func:`scaled_hessian`), so l_a, l_r ~ 1e-300 or 1e300 do not overflow its intermediates.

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
    >>> from cno_analysis.pair import closed_form_spacing
    >>> H = pair_hessian(closed_form_spacing(DEFAULT.potential), DEFAULT.potential)
    >>> H.shape, bool(H[0, 0] > 0), bool(abs(H[1, 1]) < 1e-12)  # stable radially, neutral across
    ((2, 2), True, True)
    """
    require_section(potential, "potential")
    h = scaled_hessian(r, potential)
    with np.errstate(over="ignore", under="ignore"):  # the true value may leave the range
        return np.ldexp(h.hessian, h.exponent)


def radial_stability(h: ScaledHessian, r_rel_error: float | None) -> tuple[str, str]:
    """``("strict_minimum" | "maximum" | "unresolved", why)`` from the sign of u''(r*).

    The sign counts only where |u''| exceeds its error bound 2 (1 + rho)(delta + 8 eps) S,
    rho = r^2 / min(l), S the term scale of :func:`scaled_hessian`, delta the relative error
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
