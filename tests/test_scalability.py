"""H-stability classification and spacing-vs-N curves against independent computations.

References: the 2-D Fourier transform u_hat(k) = pi (c_r l_r e^{-l_r k^2/4} - c_a l_a e^{-l_a k^2/4})
(proofs/scalability.md) checked by a Hankel-transform quadrature of the CasADi u; the square
lattice sum checked by Poisson summation, sum_{x in aZ^2} u(x) = a^-2 sum_{k in (2 pi/a)Z^2} u_hat(k);
the case analysis of proofs/scalability.md.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import j0

from cno_analysis.formation import scalability as S
from cno_analysis.model import numeric as num
from cno_analysis.params import DEFAULT, PotentialParams

#: quad on a smooth, exponentially decaying integrand: ~1e-10 absolute.
QUAD_ATOL = 1e-8
#: Poisson sum vs direct lattice sum: both truncated where terms are < e^{-100}; rounding of
#: ~1e5 terms O(1) gives ~1e-11.
POISSON_ATOL = 1e-9

FIG5 = DEFAULT.potential
SCALABLE = PotentialParams(c_a=1.0, l_a=1.0, c_r=3.0, l_r=0.5, sensing_distance=6.0)


@pytest.mark.parametrize("pot", [FIG5, SCALABLE, PotentialParams(c_a=2.0, l_a=0.3, c_r=1.0, l_r=1.2)])
@pytest.mark.parametrize("k", [0.0, 0.7, 2.5, 6.0])
def test_fourier_transform_matches_hankel_quadrature(pot, k):
    """u_hat(k) = 2 pi int_0^inf u(r) J0(k r) r dr, with u from the CasADi model."""
    def integrand(r):
        u, _, _ = num.radial(np.array([r]), pot)
        return float(u[0]) * j0(k * r) * r
    R = 12 * math.sqrt(max(pot.l_a, pot.l_r))
    val = 2 * math.pi * quad(integrand, 0, R, limit=400, epsabs=1e-13)[0]
    assert S.fourier_transform(k, pot) == pytest.approx(val, abs=QUAD_ATOL)


def poisson_lattice_sum(pot, a):
    m = np.arange(-40, 41) * 2 * math.pi / a
    KX, KY = np.meshgrid(m, m)
    return float(np.sum(S.fourier_transform(np.hypot(KX, KY), pot))) / a ** 2


@pytest.mark.parametrize("a", [0.2, 0.35, 0.6])
def test_lattice_sum_matches_poisson_summation(a):
    assert S.lattice_sum(FIG5, a) == pytest.approx(poisson_lattice_sum(FIG5, a), abs=POISSON_ATOL)


@pytest.mark.parametrize("c_a,l_a,c_r,l_r,verdict", [
    (1.0, 1.0, 1.0, 0.1, "catastrophic"),   # Fig. 5: c_r l_r = 0.1 < c_a l_a = 1
    (1.0, 1.0, 10.0, 0.1, "scalable"),      # border c_r l_r = c_a l_a: u_hat >= 0
    (1.0, 1.0, 9.9, 0.1, "catastrophic"),   # just below the border
    (1.0, 1.0, 3.0, 0.5, "scalable"),
    (1.0, 0.5, 1.5, 2.0, "scalable"),       # l_r > l_a, c_r >= c_a: u >= 0
    (2.0, 0.5, 1.5, 2.0, "catastrophic"),   # l_r > l_a, c_r < c_a: u(0) < 0
])
def test_classification_cases(c_a, l_a, c_r, l_r, verdict):
    pot = PotentialParams(c_a=c_a, l_a=l_a, c_r=c_r, l_r=l_r, sensing_distance=math.inf)
    h = S.h_stability(pot)
    assert h.verdict == verdict
    assert h.integral_u == pytest.approx(math.pi * (c_r * l_r - c_a * l_a), rel=1e-12)
    if verdict == "catastrophic":
        w = h.witness
        assert w is not None
        if "lattice_sum" in w:   # re-check the witness independently (Poisson)
            assert poisson_lattice_sum(pot, w["lattice_spacing"]) < 0
        else:
            assert c_r - c_a < 0
    elif l_r < l_a:
        assert h.fourier_min >= -1e-12 and h.lower_bound_B == pytest.approx((c_r - c_a) / 2)
    else:   # u >= 0 checked on a grid with the CasADi u
        r = np.linspace(0, 10, 2001)
        assert np.all(num.radial(r, pot)[0] >= 0)


def test_fig5_set_is_catastrophic_with_and_without_cutoff():
    h = S.h_stability(FIG5)
    assert (h.h_stable, h.verdict, h.with_cutoff) == (False, "catastrophic", "catastrophic")
    # truncated integral pi (c_r l_r (1 - e^{-s_d^2/l_r}) - c_a l_a (1 - e^{-s_d^2/l_a})) < 0 too
    s = FIG5.sensing_distance
    assert math.pi * (0.1 * (1 - math.exp(-s * s / 0.1)) - (1 - math.exp(-s * s))) < 0


def test_catastrophic_spacing_collapses_scalable_does_not():
    """Pure potential (alpha1 -> inf): the Fig. 5 set's nearest spacing falls by more than half
    from N = 2 to N = 50, the scalable set's stays within 25% of r*."""
    ns = (2, 10, 50)
    cat = S.spacing_curve(FIG5, 0.5, ns, pull=False)
    ok = S.spacing_curve(SCALABLE, 0.5, ns, pull=False)
    assert all(p.status == "converged" for p in cat.points + ok.points)
    c = {p.n_robots: p.median_nearest_spacing for p in cat.points}
    s = {p.n_robots: p.median_nearest_spacing for p in ok.points}
    assert c[50] < 0.5 * c[2]
    assert s[50] > 0.75 * s[2]
    assert cat.exponent < -0.5 and abs(ok.exponent) < 0.15
    assert cat.first_unsafe(0.1) == 50 and ok.first_unsafe(0.1) is None


def test_length_scales_too_far_apart_for_a_lattice_give_no_witness_not_an_error():
    """l_a = 1e200 against l_r = 0.1: a lattice witness would need ~1e203 sites. The verdict
    still follows from the theorem (c_r l_r = 1e199 < c_a l_a = 1e200: catastrophic); the
    witness is absent (it raised ValueError from numpy before). With the cut-off at s_d = 2,
    far inside u's zero (r_0 ~ 6.8), u is >= 0 and decreasing below s_d: both cut-off
    potentials are >= 0, H-stable (proved in closed form, no lattice needed)."""
    from cno_analysis.formation import scalability as sc
    pot = PotentialParams(c_a=1.0, l_a=1e200, c_r=1e200, l_r=0.1, sensing_distance=2.0)
    h = sc.h_stability(pot)
    assert h.verdict == "catastrophic" and h.witness is None
    assert (h.with_cutoff, h.controller) == ("scalable", "scalable")
    with pytest.raises(ValueError, match="sites"):
        sc.lattice_sum(pot, 0.5 * math.sqrt(0.1))
