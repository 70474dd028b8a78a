"""The eq. 6 / eq. 7 audit where the two terms of eq. 7 cancel, and at the ends of the range.

Reference, by hand (``proofs/theorem1.md`` s. 1), in 60-digit decimal: eq. 7's terms at d are
rep = (2 c_r / l_r) e^{-|d|^2/l_r} d and att = -(2 c_a / l_a) e^{-|d|^2/l_a} d; -grad(eq. 6 as
printed) - eq. 7 = -2 rep, and -grad u - eq. 7 = 0. The audit's measure is
|a - b| / (|rep| + |att|), so eq. 6's is 2 |rep| / (|rep| + |att|) and the corrected one's is 0
up to rounding (a few eps: each side is two exp-and-product terms added).

Regression: with l_r = l_a (1 - 2^-53), c_r = c_a (1 + 2^-52) the old measure |a - b| / |b|
divided by a net force that cancels and reported 2.5e307 (and 2e6 at l_r = 0.999999999999,
c_a = 0.999999): a false ``fail`` of a potential that reproduces eq. 7 exactly.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cno_analysis import audit
from cno_analysis.check import audit_section
from cno_analysis.model import symbolic as sym
from cno_analysis.params import from_dict
from cno_analysis.status import FAIL, INCONCLUSIVE, PASS

EQ6 = audit.neg_grad(sym.pair_potential_eq6_printed())
EQ7 = sym.pair_force_eq7_printed()
CORRECTED = audit.neg_grad(sym.pair_potential())

#: |a - b| of the corrected potential is rounding of two terms of size <= |rep| + |att|, each
#: formed in ~6 operations: <= ~12 eps of the scale; 1e-14 leaves a margin of 4.
ROUNDING = 1e-14

NEAR_DEGENERATE = [
    {"l_a": 1.0, "l_r": 0.9999999999999999, "c_r": 1.0000000000000002, "c_a": 1.0},
    {"l_a": 1.0, "l_r": 0.999999999999, "c_r": 1.0, "c_a": 0.999999},
]


def by_hand(theta, d) -> tuple[float, float]:
    """(|rep|, |att|) of eq. 7 at d, in decimal."""
    c_a, l_a, c_r, l_r = (Decimal(v) for v in theta)
    with localcontext() as ctx:
        ctx.prec = 60
        r2 = Decimal(d[0]) ** 2 + Decimal(d[1]) ** 2
        r = r2.sqrt()
        rep = 2 * c_r / l_r * (-r2 / l_r).exp() * r
        att = 2 * c_a / l_a * (-r2 / l_a).exp() * r
        return float(rep), float(att)


@pytest.mark.parametrize("potential", NEAR_DEGENERATE)
def test_corrected_potential_passes_where_the_net_force_cancels(potential):
    params = from_dict({"potential": potential})
    sec = audit_section.section(params)
    assert [c.status for c in sec.checks] == [PASS]
    r = audit.audit_equations(params.potential)
    assert r.corrected_matches_eq7 and r.corrected_max_rel_error <= ROUNDING
    # eq. 6's sign error is still found, on this set alone too: here rep ~ att, so the
    # measure is ~2 |rep| / (|rep| + |att|) ~ 1 at every sample
    assert not r.eq6_matches_eq7 and r.repulsive_term_sign == "opposite"
    theta = [sym.potential_vector(params.potential)]
    pts = np.random.default_rng(0).uniform(-1.5, 1.5, size=(24, 2))
    own = audit.max_rel_error(EQ6, EQ7, pts, theta)
    want = max(2 * rp / (rp + at) for rp, at in (by_hand(theta[0], p) for p in pts))
    assert own == pytest.approx(want, abs=ROUNDING)
    assert own > 0.9


def test_measure_is_relative_to_the_terms_by_hand():
    theta = [1.0, 1.0, 1.0000000000000002, 0.9999999999999999]
    for d in ([0.3, -0.2], [1.2, 0.4], [0.05, 0.01]):
        rep, att = by_hand(theta, d)
        got = audit.max_rel_error(EQ6, EQ7, [d], [theta])
        assert got == pytest.approx(2 * rep / (rep + att), abs=ROUNDING)
        assert audit.max_rel_error(CORRECTED, EQ7, [d], [theta]) <= ROUNDING


def test_strengths_of_1e300_compare_finitely_and_pass():
    # |f| ~ 1e301: norm's f^2 overflowed (inf / inf); hypot keeps the measure finite
    params = from_dict({"potential": {"c_a": 1e300, "c_r": 1e300}})
    r = audit.audit_equations(params.potential)
    assert math.isfinite(r.eq6_max_rel_error) and r.corrected_max_rel_error <= ROUNDING
    assert [c.status for c in audit_section.section(params).checks] == [PASS]


_exp = st.floats(-300.0, 300.0)


@st.composite
def _potentials(draw):
    """Anywhere in 1e-300..1e300, or a near-degenerate set at any scale."""
    c_a, l_a = 10.0 ** draw(_exp), 10.0 ** draw(_exp)
    if draw(st.booleans()):
        c_r, l_r = 10.0 ** draw(_exp), 10.0 ** draw(_exp)
    else:
        c_r = c_a * (1 + draw(st.integers(-64, 64)) * 2.0 ** -52)
        l_r = l_a * (1 - draw(st.integers(1, 64)) * 2.0 ** -53)
    if l_r == l_a:
        l_r = math.nextafter(l_a, 0.0)
    return {"c_a": c_a, "l_a": l_a, "c_r": c_r, "l_r": l_r}


def formable(c, l, d) -> bool:
    """Both factors of the term (2 c / l) e^{-|d|^2/l} |d| and the term are normal doubles."""
    r2 = float(d[0]) ** 2 + float(d[1]) ** 2
    pre, e = 2 * c / l, math.exp(-r2 / l)
    return all(1e-300 < v < 1e300 for v in (pre, e, pre * e * math.sqrt(r2)))


@settings(max_examples=120)
@given(_potentials())
def test_audit_is_never_a_false_fail_and_finds_eq6_where_detectable(potential):
    params = from_dict({"potential": potential})
    [check] = audit_section.section(params).checks
    assert check.status in (PASS, INCONCLUSIVE)     # the corrected potential IS eq. 7's
    assert check.status != FAIL
    theta = [sym.potential_vector(params.potential)]
    pts = np.random.default_rng(0).uniform(-1.5, 1.5, size=(24, 2))
    corr = audit.max_rel_error(CORRECTED, EQ7, pts, theta)
    assert not corr > ROUNDING
    # eq. 6 on this set alone: detected wherever by hand its measure is not rounding, at the
    # samples where the float model can form the terms (its factors 2 c / l and e^{-r^2/l}
    # normal; the attractive term may instead be negligible, if its 2 c / l is finite: an
    # inf times an underflowed 0 is NaN, which check_section reports as inconclusive)
    c_a, l_a, c_r, l_r = theta[0]
    ok, want = [], 0.0
    for p in pts:
        rep, att = by_hand(theta[0], p)
        negligible = att < 1e-20 * rep and 2 * c_a / l_a < 1e300
        if formable(c_r, l_r, p) and (formable(c_a, l_a, p) or negligible):
            want = max(want, 2 * rep / (rep + att))
            ok.append(p)
    if ok and want > 1e-10:
        own = audit.max_rel_error(EQ6, EQ7, ok, theta)
        assert own > audit.MATCH_RTOL
        assert own == pytest.approx(want, abs=ROUNDING)
