"""Pair equilibrium and Theorem 1 against independent computations.

References: the closed form r*^2 = l_a l_r ln(c_r l_a/(c_a l_r))/(l_a - l_r) (proofs/theorem1.md);
scipy's brentq on u'(r) typed here in numpy; the radial Hessian eigenvalue closed form
u''(r*) = 4 r*^2 (c_a/l_a) e^{-r*^2/l_a} (1/l_r - 1/l_a) (proofs/theorem1.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from scipy.optimize import brentq

from cno_analysis import pair
from cno_analysis.check.pair_section import SPACING_RTOL
from cno_analysis.params import DEFAULT, PotentialParams

from .strategies import potentials

# brentq's xtol/rtol below make its own error ~1e-14 relative; 1e-10 leaves room for it.
BRENTQ_RTOL = 1e-10


def du_reference(r, c_a, l_a, c_r, l_r):
    """u'(r) for u = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a}, differentiated by hand."""
    return -2 * r * c_r / l_r * np.exp(-r * r / l_r) + 2 * r * c_a / l_a * np.exp(-r * r / l_a)


def brentq_spacing(pot):
    """Independent r*: bracket u'(r)/r on a grid, then scipy's brentq."""
    theta = (pot.c_a, pot.l_a, pot.c_r, pot.l_r)
    g = lambda r: du_reference(r, *theta) / r  # noqa: E731
    r = np.geomspace(1e-6, math.sqrt(700 * max(pot.l_a, pot.l_r)), 20000)
    vals = g(r)
    idx = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
    if idx.size == 0:
        return None
    return brentq(lambda x: float(g(x)), r[idx[0]], r[idx[0] + 1], xtol=1e-300,
                  rtol=4 * np.finfo(float).eps)


def test_fig5_spacing_three_ways():
    pot = DEFAULT.potential
    closed = math.sqrt(1 * 0.1 * math.log(1 * 1 / (1 * 0.1)) / (1 - 0.1))  # Fig. 5 set in the closed form
    a = pair.analyse_pair(pot)
    assert a.exists and a.stable and a.sensed_at_equilibrium
    assert a.spacing == pytest.approx(closed, rel=SPACING_RTOL)
    assert a.spacing == pytest.approx(brentq_spacing(pot), rel=BRENTQ_RTOL)


@given(potentials())
def test_closed_form_rootfinder_and_brentq_agree(pot):
    a = pair.analyse_pair(pot)
    ref = brentq_spacing(pot)
    closed = pair.closed_form_spacing(pot)
    assert (ref is None) == (closed is None) == (a.spacing is None)
    if ref is None:
        assert not a.exists
        return
    # The defining equation first: u'(r*) = 0 relative to the size of its two terms.
    scale = 2 * a.spacing * pot.c_a / pot.l_a * math.exp(-a.spacing ** 2 / pot.l_a)
    assert abs(du_reference(a.spacing, pot.c_a, pot.l_a, pot.c_r, pot.l_r)) <= 1e-9 * scale
    assert a.spacing == pytest.approx(closed, rel=SPACING_RTOL)
    assert a.spacing == pytest.approx(ref, rel=BRENTQ_RTOL)


def test_closed_form_spacing_over_the_whole_float_range_matches_60_digit_decimal():
    """Parameters from 1e-300 to 1e300, where c_r l_a, c_a l_r or l_a l_r overflow or underflow
    (these raised ZeroDivisionError, or gave inf or None, before): r* against the closed form in
    60-digit decimal arithmetic. The bound: ln's argument or the sum of the four logarithms
    carries an absolute error <= eps (sum |ln theta| + 4); ln amplifies it by 1 / |L| near a
    ratio of 1, the square root halves it; K and the root add a few eps; factor 4 for safety."""
    from decimal import Decimal, localcontext
    eps = np.finfo(float).eps
    rng = np.random.default_rng(20261217)
    checked = 0
    for it in range(4000):
        e = rng.uniform(-300, 300, 4) if it % 2 else rng.uniform(-4, 4, 4)
        c_a, l_a, c_r, l_r = (float(v) for v in 10.0 ** e)
        if l_a == l_r:
            continue
        pot = PotentialParams(c_a=c_a, l_a=l_a, c_r=c_r, l_r=l_r, sensing_distance=math.inf)
        got = pair.closed_form_spacing(pot)
        with localcontext() as ctx:
            ctx.prec = 60
            D = Decimal
            L = (D(c_r) * D(l_a) / (D(c_a) * D(l_r))).ln()
            r2 = D(l_a) * D(l_r) / (D(l_a) - D(l_r)) * L
            want = float(r2.sqrt()) if r2 > 0 else None
        assert (got is None) == (want is None), (c_a, l_a, c_r, l_r, got, want)
        if want is not None:
            logs = sum(abs(math.log(v)) for v in (c_a, l_a, c_r, l_r))
            tol = 4 * eps * (4 + (logs + 4) / (2 * abs(float(L))))
            assert abs(got - want) <= tol * want, (c_a, l_a, c_r, l_r, got, want)
            checked += 1
    assert checked > 1000


@given(potentials())
def test_hessian_eigenvalues_match_closed_form_and_matrix_spectrum(pot):
    a = pair.analyse_pair(pot)
    if not a.exists:
        return
    r = a.spacing
    E = pot.c_a / pot.l_a * math.exp(-r * r / pot.l_a)
    radial = 4 * r * r * E * (1 / pot.l_r - 1 / pot.l_a)
    rad, tan = a.hessian_eigenvalues
    # u'' at the root is a difference of O(c/l) terms; absolute error ~ eps * c/l.
    assert rad == pytest.approx(radial, rel=1e-7, abs=1e-12 * (pot.c_a / pot.l_a + pot.c_r / pot.l_r))
    assert abs(tan) <= 1e-9 * (pot.c_a / pot.l_a + pot.c_r / pot.l_r)
    eig = np.linalg.eigvalsh(pair.pair_hessian(r, pot))
    np.testing.assert_allclose(sorted(eig), sorted([rad, tan]), atol=1e-10 * max(1.0, abs(rad)))
    assert a.stable == (rad > 0)


def stable_zero_by_search(pot) -> bool:
    """Independent stability verdict: u' changes sign from - to + (a minimum of u) for some r > 0."""
    theta = (pot.c_a, pot.l_a, pot.c_r, pot.l_r)
    r = np.geomspace(1e-6, math.sqrt(700 * max(pot.l_a, pot.l_r)), 20000)
    g = du_reference(r, *theta) / r
    return bool(np.any((g[:-1] < 0) & (g[1:] > 0)))


@given(potentials())
def test_theorem1_printed_equals_derived_equals_search(pot):
    t = pair.theorem1(pot)
    search = stable_zero_by_search(pot)
    assert t.printed == t.derived == search


def test_theorem1_literal_power_form_where_it_does_not_overflow():
    # The printed inequality evaluated literally, on a grid where x**p stays finite.
    for c_r in [0.05, 0.09, 0.11, 1.0, 3.0]:
        for l_r in [0.05, 0.1, 0.5, 2.0]:
            pot = PotentialParams(1.0, 1.0, c_r, l_r, math.inf)
            literal = 1.0 > l_r and (c_r * 1.0 / (1.0 * l_r)) ** (1.0 / l_r) > 1
            assert pair.theorem1(pot).printed == literal


def test_no_equilibrium_and_unstable_cases():
    weak = PotentialParams(1.0, 1.0, 0.05, 0.1, math.inf)   # c_r l_a < c_a l_r: pure attraction wins
    a = pair.analyse_pair(weak)
    assert not a.exists and a.spacing is None and not a.stable
    inverted = PotentialParams(1.0, 0.1, 0.05, 1.0, math.inf)  # l_a < l_r, root exists: a maximum
    b = pair.analyse_pair(inverted)
    assert b.exists and not b.stable and b.hessian_eigenvalues[0] < 0
    assert not pair.theorem1(inverted).printed


def test_cutoff_below_spacing_is_not_sensed_and_jump_is_force_at_cutoff():
    pot = PotentialParams(1.0, 1.0, 1.0, 0.1, 0.4)
    a = pair.analyse_pair(pot)
    assert a.exists and not a.sensed_at_equilibrium
    assert a.cutoff_force_jump == pytest.approx(abs(du_reference(0.4, 1.0, 1.0, 1.0, 0.1)), rel=1e-12)
    t = pair.theorem1(pot)
    assert t.printed and not t.claim_holds_for_pair


def test_theorem1_printed_condition_where_the_products_underflow():
    """c_a l_r = 1e-400 underflows to 0 (ZeroDivisionError before): the printed condition
    l_a > l_r and c_r l_a > c_a l_r holds (1 > 1e-400), as in exact arithmetic."""
    pot = PotentialParams(c_a=1e-200, l_a=1.0, c_r=1.0, l_r=1e-200, sensing_distance=math.inf)
    assert pair.theorem1(pot).printed is True
    flipped = PotentialParams(c_a=1.0, l_a=1e-200, c_r=1e-200, l_r=1e-201,
                              sensing_distance=math.inf)  # c_r l_a = 1e-400 < c_a l_r = 1e-201
    assert pair.theorem1(flipped).printed is False
