"""The pair analysis at the ends of the float range and near degeneracy, against 60-digit decimal.

References (``proofs/theorem1.md`` s. 2-3), evaluated here in :mod:`decimal` from the exact
values of the float inputs:

- r*^2 = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r);
- u''(r) = sum_x s_x E_x(r) (4 r^2 / l_x - 2), E_x(r) = (c_x / l_x) e^{-r^2/l_x}, s_rep = +1,
  s_att = -1 (u = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a} differentiated twice by hand), and at r*
  u''(r*) = 4 r*^2 E (1/l_r - 1/l_a).

Regressions: ``closed_form_spacing`` took the log of a rounded ratio (1.9999999999999996 for
an exact sqrt(3)); ``pair.equilibrium`` said "a maximum" at l ~ 1e-300 (u'' = NaN) and
l ~ 1e300 (u'' = -2.2e-313) where u''(r*) = +1.28e301 and +1.28e-299.
"""

from __future__ import annotations

import math
import sys
import warnings
from decimal import Decimal, localcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cno_analysis import pair
from cno_analysis.check.pair_section import pair_section, theorem1_section
from cno_analysis.pair.analysis import analyse_pair_uncached
from cno_analysis.pair.closed_form import CLOSED_FORM_RTOL
from cno_analysis.pair.stability import ScaledHessian, radial_stability, scaled_hessian
from cno_analysis.params import PotentialParams, from_dict
from cno_analysis.status import FAIL, INCONCLUSIVE, PASS

EPS = sys.float_info.epsilon
PREC = 60

FILE_A = from_dict({"potential": {"l_a": 1e-300, "l_r": 1e-301, "c_r": 100.0, "c_a": 1.0,
                                  "sensing_distance": 1e-149}})
FILE_B = from_dict({"potential": {"l_a": 1e300, "l_r": 1e299, "c_r": 100.0,
                                  "sensing_distance": math.inf}})


def exact_r2(c_a, l_a, c_r, l_r) -> Decimal:
    with localcontext() as ctx:
        ctx.prec = PREC
        D = Decimal
        L = (D(c_r) * D(l_a) / (D(c_a) * D(l_r))).ln()
        return D(l_a) * D(l_r) / (D(l_a) - D(l_r)) * L


def exact_spacing(pot) -> float | None:
    r2 = exact_r2(pot.c_a, pot.l_a, pot.c_r, pot.l_r)
    with localcontext() as ctx:
        ctx.prec = PREC
        return float(r2.sqrt()) if r2 > 0 else None


def exact_curvature(pot, r: float) -> tuple[Decimal, Decimal]:
    """(u''(r), S(r)) in decimal at the float r; S = sum_x E_x (2 + 4 r^2 / l_x) is the size of
    the terms u'' is the difference of."""
    with localcontext() as ctx:
        ctx.prec = PREC
        D = Decimal
        r2 = D(r) * D(r)
        total, size = D(0), D(0)
        for sign, c, l in ((1, pot.c_r, pot.l_r), (-1, pot.c_a, pot.l_a)):
            E = D(c) / D(l) * (-r2 / D(l)).exp()
            total += sign * E * (4 * r2 / D(l) - 2)
            size += E * (2 + 4 * r2 / D(l))
        return total, size


def exact_curvature_at_root(pot) -> Decimal:
    """u''(r*) = 4 r*^2 E (1/l_r - 1/l_a) at the exact r*."""
    s = exact_r2(pot.c_a, pot.l_a, pot.c_r, pot.l_r)
    with localcontext() as ctx:
        ctx.prec = PREC
        D = Decimal
        E = D(pot.c_a) / D(pot.l_a) * (-s / D(pot.l_a)).exp()
        return 4 * s * E * (1 / D(pot.l_r) - 1 / D(pot.l_a))


def statuses(params) -> dict:
    return {c.name: c.status for c in
            pair_section(params).checks + theorem1_section(params).checks}


# ----------------------------------------------------------------------------- D4: closed form


def test_closed_form_spacing_where_the_ratio_rounds_to_one_is_sqrt3():
    # c_r = 1 + 2^-52, l_r = 1 - 2^-53: ln q = 3 2^-53 + O(2^-104), 1/l_r - 1 = 2^-53 + O(2^-106)
    pot = PotentialParams(c_a=1.0, l_a=1.0, c_r=1 + 2.0 ** -52, l_r=1 - 2.0 ** -53,
                          sensing_distance=math.inf)
    want = exact_spacing(pot)
    assert abs(want - math.sqrt(3.0)) <= 2 * EPS       # the exact value is sqrt(3) + O(2^-51)
    got = pair.closed_form_spacing(pot)
    assert abs(got - want) <= CLOSED_FORM_RTOL * want, (got, want)


def _random_sets(n: int, seed: int):
    """Whole-range, moderate and near-degenerate sets (c_r/c_a and l_r/l_a within 64 ulps of 1
    at every scale), and subnormal lengths."""
    rng = np.random.default_rng(seed)
    for it in range(n):
        kind = it % 5
        if kind == 0:
            yield tuple(float(v) for v in 10.0 ** rng.uniform(-300, 300, 4))
        elif kind == 1:
            yield tuple(float(v) for v in 10.0 ** rng.uniform(-4, 4, 4))
        elif kind in (2, 3):
            lo, hi = (-300, 300) if kind == 2 else (-3, 3)
            c_a, l_a = (float(v) for v in 10.0 ** rng.uniform(lo, hi, 2))
            k1, k2 = (int(k) for k in rng.integers(-64, 65, 2))
            yield c_a, l_a, c_a * (1 + k1 * EPS), l_a * (1 - k2 * EPS / 2)
        else:
            c_a, c_r = (float(v) for v in 10.0 ** rng.uniform(-3, 3, 2))
            l_a = float(10.0 ** rng.uniform(-310, -300))
            yield c_a, l_a, c_r, float(5e-324 * rng.integers(1, 2 ** 20))


def test_closed_form_spacing_matches_60_digit_decimal_on_random_and_near_degenerate_sets():
    """Within CLOSED_FORM_RTOL (8 eps; its derivation is at its definition) of the exact value;
    the old sum-of-logs/rounded-ratio form was off by up to 100% in the near-degenerate sets."""
    checked = 0
    for c_a, l_a, c_r, l_r in _random_sets(5000, 20260601):
        if l_a == l_r:
            continue
        pot = PotentialParams(c_a=c_a, l_a=l_a, c_r=c_r, l_r=l_r, sensing_distance=math.inf)
        got = pair.closed_form_spacing(pot)
        want = exact_spacing(pot)
        assert (got is None) == (want is None), (c_a, l_a, c_r, l_r, got, want)
        if want is not None:
            assert abs(got - want) <= CLOSED_FORM_RTOL * want, (c_a, l_a, c_r, l_r, got, want)
            checked += 1
    assert checked > 2000


_positive = st.floats(min_value=5e-324, max_value=sys.float_info.max, allow_subnormal=True)


@st.composite
def _float_sets(draw):
    """Any positive finite doubles, or c_r, l_r a few ulps from c_a, l_a."""
    c_a, l_a = draw(_positive), draw(_positive)
    if draw(st.booleans()):
        c_r, l_r = draw(_positive), draw(_positive)
    else:
        c_r, l_r = c_a, l_a
        for _ in range(draw(st.integers(0, 8))):
            c_r = math.nextafter(c_r, math.inf if draw(st.booleans()) else 0.0)
        for _ in range(draw(st.integers(1, 8))):
            l_r = math.nextafter(l_r, math.inf if draw(st.booleans()) else 0.0)
    if not 0 < c_r < math.inf:          # stepped past the largest double
        c_r = c_a
    if not 0 < l_r < math.inf or l_r == l_a:
        l_r = math.nextafter(l_a, 0.0) if l_a > 5e-324 else 1e-323
    return c_a, l_a, c_r, l_r


@settings(max_examples=300)
@given(_float_sets())
def test_closed_form_spacing_property_over_all_positive_doubles(theta):
    c_a, l_a, c_r, l_r = theta
    pot = PotentialParams(c_a=c_a, l_a=l_a, c_r=c_r, l_r=l_r, sensing_distance=math.inf)
    got = pair.closed_form_spacing(pot)
    want = exact_spacing(pot)
    assert (got is None) == (want is None)
    if want is not None:
        assert abs(got - want) <= CLOSED_FORM_RTOL * want


# ----------------------------------------------------------------------------- D2: u''(r*)


@pytest.mark.parametrize("params, value", [(FILE_A, 1.2825e301), (FILE_B, 1.2825e-299)])
def test_pair_equilibrium_at_extreme_lengths_is_a_stable_minimum(params, value):
    pot = params.potential
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # docs/interface.md s. 6: no numpy warnings
        a = analyse_pair_uncached(pot)             # not the per-process cache: evaluate here
        st_ = statuses(params)
    assert a.exists and a.stable and a.stability == "strict_minimum"
    assert st_["pair.equilibrium"] == PASS and st_["theorem1.condition"] == PASS
    rad = a.hessian_eigenvalues[0]
    # against the closed form at the exact r*: the rootfinder's r is within
    # spacing_rel_error + CLOSED_FORM_RTOL (~1e-14) of r*, which moves u'' by <= (2 rho + 2)
    # times that times S (radial_stability), rho ~ 8 and S / u'' ~ 1.4 here: <= 1e-12
    want = float(exact_curvature_at_root(pot))
    assert want == pytest.approx(value, rel=1e-4)
    assert rad == pytest.approx(want, rel=1e-11)
    # against u'' by hand at the float r itself: only the model's rounding, which the error
    # bound of radial_stability puts at (16 + 4 rho) eps S
    at_r, size = exact_curvature(pot, a.spacing)
    rho = a.spacing ** 2 / min(pot.l_a, pot.l_r)
    assert abs(rad - float(at_r)) <= (16 + 4 * rho) * EPS * float(size)


def test_unresolvable_curvature_is_inconclusive_never_a_maximum():
    # l_r = l_a (1 - 1e-9): u'' is ~5e-10 of the terms it is the difference of, and the
    # rootfinder's r* is 5e-7 off the closed form (the terms of u' cancel as well)
    l_r = 1 - 1e-9
    p = from_dict({"potential": {"c_a": 1.0, "l_a": 1.0, "c_r": math.exp(5e-10) * l_r,
                                 "l_r": l_r, "sensing_distance": math.inf}})
    a = analyse_pair_uncached(p.potential)
    assert a.exists and a.stability == "unresolved" and not a.stable
    assert statuses(p)["pair.equilibrium"] == INCONCLUSIVE


def test_no_exact_rescaling_or_a_non_finite_curvature_is_unresolved():
    # c_r / c_a ~ 2e631: no power of two brings both strengths into range
    pot = PotentialParams(c_a=5e-324, l_a=1.0, c_r=1e308, l_r=0.1, sensing_distance=math.inf)
    h = scaled_hessian(3.0, pot)
    assert not h.exact
    assert radial_stability(h, 0.0)[0] == "unresolved"
    nan = ScaledHessian(np.full((2, 2), math.nan), 1.0, 1.0, 0, True)
    assert radial_stability(nan, 0.0)[0] == "unresolved"
    assert radial_stability(scaled_hessian(0.5, pot), None)[0] == "unresolved"


def test_a_maximum_still_fails():
    p = from_dict({"potential": {"c_a": 1.0, "l_a": 0.1, "c_r": 0.05, "l_r": 1.0}})
    a = pair.analyse_pair(p.potential)
    assert a.stability == "maximum" and not a.stable
    assert statuses(p)["pair.equilibrium"] == FAIL


def test_rescaled_hessian_is_the_plain_one_in_the_ordinary_range():
    # powers of two change no bit of the products: the Fig. 5 set's Hessian is unchanged
    from cno_analysis.model import numeric as num
    from cno_analysis.params import DEFAULT

    r = pair.closed_form_spacing(DEFAULT.potential)
    plain = -num.pair_force_batch([[r, 0.0]], DEFAULT.potential)[1][0]
    np.testing.assert_allclose(pair.pair_hessian(r, DEFAULT.potential), plain,
                               rtol=4 * EPS, atol=4 * EPS * abs(plain[0, 0]))


@st.composite
def _extreme_potentials(draw):
    """Lengths anywhere in 1e-300..1e300 with l_a / l_r in [1e-2, 1e2] (|ln| >= 0.05), strengths
    with c/l in about 1e-300..1e300 (where the model's terms are representable)."""
    e_l = draw(st.floats(-300, 300))
    l_a = 10.0 ** e_l
    ratio = draw(st.floats(0.05, 4.6)) * (1 if draw(st.booleans()) else -1)
    l_r = l_a * math.exp(-ratio)
    e_c = draw(st.floats(max(-300, e_l - 290), min(300, e_l + 290)))
    c_a = 10.0 ** e_c
    c_r = c_a * math.exp(draw(st.floats(-6.0, 6.0)))
    return PotentialParams(c_a=c_a, l_a=l_a, c_r=c_r, l_r=l_r, sensing_distance=math.inf)


@settings(max_examples=150)
@given(_extreme_potentials())
def test_pair_stability_verdict_is_right_or_unresolved_over_the_range(pot):
    """Where r* exists it is a minimum iff l_a > l_r (proofs/theorem1.md s. 3): the verdict is
    that or "unresolved", never the other; a resolved u'' lies within its stated error bound of
    u'' by hand at the same r (60 digits)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = analyse_pair_uncached(pot)
    if not a.exists:
        assert a.stability == "none"
        return
    truth = "strict_minimum" if pot.l_a > pot.l_r else "maximum"
    assert a.stability in (truth, "unresolved")
    if a.stability == "unresolved":
        return
    at_r, size = exact_curvature(pot, a.spacing)
    rad = a.hessian_eigenvalues[0]
    rho = a.spacing ** 2 / min(pot.l_a, pot.l_r)
    bound = (16 + 4 * rho) * EPS * float(size)
    if math.isfinite(bound) and bound > 1e-290:   # else the scaled-back value is subnormal
        assert abs(rad - float(at_r)) <= bound, (rad, float(at_r), bound)
