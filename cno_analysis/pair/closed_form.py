"""The pair spacing in closed form: r*^2 = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r).

Evaluated to a few ulps over the whole positive float range (derivation in
``proofs/theorem1.md``; the error bound in docs/pair.md).
"""

from __future__ import annotations

import math
import sys

from ..model import symbolic as sym
from ..params import PotentialParams, require_section

__all__ = ["CLOSED_FORM_RTOL", "log_ratio", "closed_form_spacing"]

#: Relative error bound of the closed-form r* (derived and measured in docs/pair.md).
CLOSED_FORM_RTOL = 8 * sys.float_info.epsilon


def log_ratio(c_a: float, l_a: float, c_r: float, l_r: float) -> float:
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
    log_q = log_ratio(c_a, l_a, c_r, l_r)
    # r*^2 = small * t * |ln q|, t = big / (big - small): no l_a l_r to overflow (docs/pair.md)
    big, small = max(l_a, l_r), min(l_a, l_r)
    if (l_a > l_r) != (log_q > 0) or log_q == 0:
        return None
    t = big / (big - small)
    # square roots first: r*^2 itself may leave the float range (r* ~ 1e164 or 1e-170 does not)
    return math.sqrt(abs(log_q)) * math.sqrt(small) * math.sqrt(t)
