"""The coupled formation loop (small gain) and the Fig. 4 horizon bound d(T), against the
simulator (cno_analysis.simulate)."""

import math

import numpy as np
import pytest

from cno_analysis.model import numeric as num
from cno_analysis.params import DEFAULT
from cno_analysis.simulate import simulate
from cno_analysis.tracking import coupled
from cno_analysis.testing.bounds import TRACKING_BOUND_RTOL


def line_scenario(**formation):
    return DEFAULT.replace(formation=formation,
                           reference={"type": "line", "velocity": [1.0, 0.0]},
                           scenario={"duration": 20.0, "initial_region": [-1.0, 1.0, -1.0, 1.0]})


def tail_rho(result, t_from):
    rho = np.linalg.norm(result.desired - result.state[:, :, :2], axis=2)
    return rho[result.t > t_from]


def test_L_is_the_pair_jacobian_norm():
    # spectral norm of the 2x2 Jacobian = max(|u''(r)|, |u'(r)/r|) (radial, tangential);
    # at r = 0 both are |2 c_a/l_a - 2 c_r/l_r| = 18 for the Fig. 5 potential, the sup.
    L, r_at = coupled.pair_jacobian_bound(DEFAULT.potential)
    r = np.linspace(1e-6, DEFAULT.potential.sensing_distance, 20001)
    _, du, d2u = num.radial(r, DEFAULT.potential)
    brute = max(np.max(np.abs(d2u)), np.max(np.abs(du / r)))
    assert L == pytest.approx(brute, rel=1e-8)
    p = DEFAULT.potential
    assert L == pytest.approx(abs(2 * p.c_a / p.l_a - 2 * p.c_r / p.l_r), rel=1e-12)
    assert r_at == 0.0


@pytest.mark.parametrize("seed", range(5))
def test_L_is_the_radial_and_tangential_maximum_for_random_potentials(seed):
    """On random potentials: L from the pair-force Jacobians along a ray (CasADi's pair_force)
    equals max(|u''(r)|, |u'(r)/r|) from the radial profile on the same grid, and is attained
    at r_at; the grid's r = 0 uses the limit u'(r)/r -> u''(0)."""
    from cno_analysis.params import PotentialParams

    rng = np.random.default_rng(seed)
    for _ in range(20):
        p = PotentialParams(c_a=float(10 ** rng.uniform(-1, 1)), l_a=float(10 ** rng.uniform(-2, 1)),
                            c_r=float(10 ** rng.uniform(-1, 2)), l_r=float(10 ** rng.uniform(-2, 1)),
                            sensing_distance=float(rng.uniform(0.2, 6.0)))
        L, r_at = coupled.pair_jacobian_bound(p)
        r_max = min(p.sensing_distance, 10.0 * math.sqrt(max(p.l_a, p.l_r)))
        r = np.linspace(0.0, r_max, 20001)[1:]
        _, du, d2u = num.radial(r, p)
        _, _, d2u0 = num.radial(np.array([0.0]), p)
        brute = max(np.max(np.abs(d2u)), np.max(np.abs(du / r)), abs(float(d2u0[0])))
        assert L == pytest.approx(brute, rel=1e-9)
        assert 0.0 <= r_at <= r_max


def test_small_gain_holds_and_bounds_the_simulated_formation():
    params = line_scenario(n_robots=2, alpha1=0.02)
    sg = coupled.small_gain(params, 1 / params.tracking.gamma)
    assert sg.holds and sg.loop_gain == pytest.approx(2 * 0.02 * 18.0 * 1, rel=1e-9)
    res = simulate(params)
    assert res.status == "ok"
    assert tail_rho(res, 14.0).max() <= sg.d * (1 + TRACKING_BOUND_RTOL)


def test_violating_the_small_gain_condition():
    # Found by experiment (this test is its record): the default alpha1 = 0.5 violates the
    # condition by a factor ~340 yet the formation translates rigidly and every robot trails at
    # W/gamma; alpha1 = 10 really misbehaves, the errors grow far past the single-robot bound.
    default = line_scenario(n_robots=20)
    assert not coupled.small_gain(default, 0.2).holds
    ok = tail_rho(simulate(default), 14.0)
    assert ok.max() == pytest.approx(1.0 / 5.0, rel=1e-3)
    wild = line_scenario(n_robots=5, alpha1=10.0)
    assert not coupled.small_gain(wild, 0.2).holds
    bad = tail_rho(simulate(wild), 14.0)
    assert bad.max() > 10 * (1.0 / 5.0)


def test_horizon_bound_for_the_fig4_chirp():
    T = 8.0
    params = DEFAULT.replace(formation={"n_robots": 1}, reference={"type": "chirp"},
                             scenario={"duration": T, "initial_state": [[-0.5, 0.4, 1.0]]})
    res = simulate(params)
    assert res.status == "ok"
    rho = np.linalg.norm(res.desired[:, 0] - res.state[:, 0, :2], axis=1)
    t = res.t
    # the speed bound: W(T) = sqrt(1 + 4 T^2) is >= the recorded reference speed
    speed = np.hypot(1.0, 2 * t * np.cos(t * t))
    assert speed.max() <= coupled.chirp_speed_bound(T)
    # rigorous envelope from t0 = 1 (|dphi| <= pi e^{-k} there)
    t0 = 1.0
    th0 = math.pi * math.exp(-params.tracking.k * t0)
    i0 = int(np.searchsorted(t, t0))
    env = coupled.horizon_envelope(t[i0:], rho[i0], t[i0], T, params.tracking.gamma, th0)
    assert np.all(rho[i0:] <= env * (1 + TRACKING_BOUND_RTOL))
    dT = coupled.horizon_bound(T, params.tracking.gamma)
    assert rho[t > T / 2].max() <= dT
