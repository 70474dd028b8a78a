"""H-stability with the sensing cut-off (formation/truncated.py) against independent numpy
computations: every proof the classifier gives is re-checked here from the closed forms, and
the collapsing families are re-evaluated; the check's verdict follows the potential the
controller descends, (u - u(s_d)) 1{r < s_d} (audit 2026-12-18: a provably H-stable cut-off
set was failed on its untruncated u)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from cno_analysis.formation import scalability as S
from cno_analysis.formation import truncated as T
from cno_analysis.params import DEFAULT, PotentialParams


def u_np(r, p):
    r2 = np.square(np.asarray(r, dtype=float))
    return p.c_r * np.exp(-r2 / p.l_r) - p.c_a * np.exp(-r2 / p.l_a)


def w_np(r, p, continuous):
    r = np.asarray(r, dtype=float)
    shift = u_np(p.sensing_distance, p) if continuous else 0.0
    return np.where(r < p.sensing_distance, u_np(r, p) - shift, 0.0)


def lattice_sum_np(p, a, continuous, kind="square"):
    s = p.sensing_distance
    m = int(math.ceil(s / a)) + 1
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    if kind == "square":
        x, y = i * a, j * a
    else:
        x, y = (i + 0.5 * j) * a, j * a * math.sqrt(3) / 2
    return float(np.sum(w_np(np.hypot(x, y).ravel(), p, continuous)))


def energy_np(P, p, continuous):
    d = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=-1)
    iu = np.triu_indices(len(P), 1)
    return float(np.sum(w_np(d[iu], p, continuous)))


def verify_independently(p, continuous, res):
    """Re-derive the classifier's claim without its code."""
    s = p.sensing_distance
    r = np.linspace(0.0, s, 20001)[:-1]
    w = w_np(r, p, continuous)
    if res.verdict == T.SCALABLE:
        if res.minorant_mu is None:
            assert res.lower_bound_B == 0.0
            assert w.min() >= -1e-12 * (p.c_r + p.c_a)
        else:
            mu = res.minorant_mu
            Bmu = p.c_r * p.l_r / mu
            assert mu > p.l_r
            k = np.linspace(0, 60 / math.sqrt(p.l_r), 20001)
            # the transform pi (c_r l_r e^{-l_r k^2/4} - B mu e^{-mu k^2/4}) >= 0
            ft = p.c_r * p.l_r * np.exp(-p.l_r * k * k / 4) - Bmu * mu * np.exp(-mu * k * k / 4)
            assert ft.min() >= -1e-12 * p.c_r * p.l_r
            rr = np.concatenate([r, np.linspace(s, s + 10 * math.sqrt(max(p.l_a, mu)), 20001)])
            phi = p.c_r * np.exp(-rr ** 2 / p.l_r) - Bmu * np.exp(-rr ** 2 / mu)
            scale = p.c_r + p.c_a
            assert np.all(phi <= w_np(rr, p, continuous) + 1e-10 * scale)
            assert res.lower_bound_B == pytest.approx((p.c_r - Bmu) / 2, rel=1e-12)
        # E_N >= -B N on the configurations most likely to break it: stacks on lattices
        for a in s * np.array([0.9, 0.5, 0.3, 0.15]):
            for kind in ("square", "triangular"):
                # k robots on every site of a large patch: E/N -> k S/2 - w(0)/2
                S_a = lattice_sum_np(p, a, continuous, kind)
                assert S_a >= -1e-9 * (p.c_r + p.c_a) * (s / a) ** 2, (a, kind, S_a)
    elif res.verdict == T.CATASTROPHIC:
        wit = res.witness
        w0 = float(w_np(0.0, p, continuous))
        if wit["kind"] == "all robots on one point":
            assert w0 < 0
        elif "fine lattice" in wit["kind"]:
            integral = 2 * math.pi * quad(lambda x: x * float(w_np(x, p, continuous)), 0, s,
                                          limit=400, points=[math.sqrt(p.l_r)])[0]
            assert integral < 0 and integral == pytest.approx(wit["integral"], rel=1e-6,
                                                              abs=1e-12 * (p.c_r + p.c_a))
        elif "two stacks" in wit["kind"]:
            assert w0 + float(w_np(wit["distance"], p, continuous)) < 0
        elif "triangle" in wit["kind"]:
            assert 3 * w0 + 6 * float(w_np(wit["side"], p, continuous)) < 0
        else:
            kind = "triangular" if "triangular" in wit["kind"] else "square"
            S_a = lattice_sum_np(p, wit["lattice_spacing"], continuous, kind)
            assert S_a < 0 and S_a == pytest.approx(wit["lattice_sum"], rel=1e-9)


POTENTIALS = st.builds(
    lambda c_a, l_a, cr, lr, sd: PotentialParams(c_a=c_a, l_a=l_a, c_r=c_a * cr, l_r=l_a * lr,
                                                 sensing_distance=sd * math.sqrt(l_a)),
    st.floats(0.1, 10), st.floats(0.05, 5), st.floats(0.3, 30),
    st.floats(0.01, 3).filter(lambda x: abs(x - 1) > 1e-3), st.floats(0.2, 4))


@settings(max_examples=60, deadline=None)
@given(POTENTIALS, st.booleans())
def test_every_cutoff_verdict_is_confirmed_independently(p, continuous):
    res = T.classify(p, continuous=continuous)
    verify_independently(p, continuous, res)


CASES = {
    # audit D1: r* = 0.7145 < s_d, all other checks pass; untruncated catastrophic
    "d1": (PotentialParams(c_a=1, l_a=1, c_r=9.9, l_r=0.1, sensing_distance=0.9),
           "scalable", "scalable"),
    # audit s17: the truncated u collapses on a triangular lattice, the continuous one not
    "s17": (PotentialParams(c_a=5.30045, l_a=2.21137, c_r=14.13807, l_r=0.044759,
                            sensing_distance=0.27522), "catastrophic", "scalable"),
    # u >= 0 but attractive at the core (l_r > l_a, c_r / l_r < c_a / l_a): u(0) < u(s_d)
    "core": (PotentialParams(c_a=1, l_a=1, c_r=1, l_r=2, sensing_distance=2),
             "scalable", "catastrophic"),
    "fig5": (DEFAULT.potential, "catastrophic", "catastrophic"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_audit_sets(name):
    p, truncated, controller = CASES[name]
    h = S.h_stability(p)
    assert (h.with_cutoff, h.controller) == (truncated, controller)
    for cont in (False, True):
        verify_independently(p, cont, T.classify(p, continuous=cont))


def test_attractive_core_collapses_in_the_controllers_energy():
    """The "core" set: u >= 0, so untruncated it is H-stable, but the cut-off energy of N robots
    on one point is N (N - 1) (u(0) - u(s_d)) / 2: lower than any spread-out configuration."""
    p = CASES["core"][0]
    rng = np.random.default_rng(3)
    for n in (10, 40):
        pile = energy_np(np.zeros((n, 2)), p, True)
        spread = min(energy_np(rng.uniform(-3, 3, (n, 2)), p, True) for _ in range(20))
        assert pile == pytest.approx(n * (n - 1) / 2 * float(w_np(0.0, p, True)))
        assert pile < spread
    assert S.h_stability(p).h_stable


def test_check_decides_on_the_controllers_potential():
    from cno_analysis.params import Params
    from cno_analysis.status import FAIL, PASS

    d1 = Params().replace(potential=dict(c_a=1.0, l_a=1.0, c_r=9.9, l_r=0.1,
                                         sensing_distance=0.9))
    h = S.h_stability(d1.potential)
    assert S.h_stability_status(h, 0.9)[0] == PASS and not h.h_stable
    core = CASES["core"][0]
    assert S.h_stability_status(S.h_stability(core), 2.0)[0] == FAIL
    inf = PotentialParams(c_a=1, l_a=1, c_r=9.9, l_r=0.1, sensing_distance=math.inf)
    assert S.h_stability_status(S.h_stability(inf), math.inf)[0] == FAIL


def test_extreme_length_ratio_is_a_verdict_not_an_overflow():
    """l_a / l_r = 1e306 (audit D6): the lattice size overflowed an int division."""
    for s_d in (math.inf, 2.0):
        p = PotentialParams(c_a=1.0, l_a=1000.0, c_r=1.0, l_r=1e-303, sensing_distance=s_d)
        h = S.h_stability(p)
        assert h.verdict == "catastrophic" and h.controller == "catastrophic"


def test_a_border_decided_by_rounding_prints_the_digits_that_decide_it():
    """0.7 * 0.1 = 0.06999999999999999 < 0.07 = 0.07 * 1 in floats: catastrophic, and the
    reason must not read "0.07 < 0.07" (audit D8)."""
    h = S.h_stability(PotentialParams(c_a=0.07, l_a=1.0, c_r=0.7, l_r=0.1))
    assert h.verdict == "catastrophic" and 0.7 * 0.1 < 0.07
    assert "0.06999999999999999 < c_a l_a = 0.07" in h.reason
