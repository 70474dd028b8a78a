"""The analysis against the simulator engine (cno_analysis.simulate), an independent witness:
closed-form steady errors, the adversarial target replayed open-loop, and the user-facing
helper cno_analysis.testing.bounds."""

import math

import numpy as np
import pytest

from cno_analysis.params import DEFAULT
from cno_analysis.simulate import simulate
from cno_analysis.testing import bounds as tb
from cno_analysis.tracking import adversary, bounds
from cno_analysis.tracking.analysis import certified_bound
from cno_analysis.tracking.tolerances import SIMULATOR_RTOL


def single(ff, reference, duration=12.0, q0=(-0.6, 0.3, 2.0)):
    return DEFAULT.replace(formation={"n_robots": 1}, tracking={"feedforward": ff},
                           reference=reference,
                           scenario={"duration": duration, "initial_state": [list(q0)]})


def rho_of(res):
    return np.linalg.norm(res.desired[:, 0] - res.state[:, 0, :2], axis=1)


@pytest.mark.parametrize("ff", ["exact", "none"])
def test_simulator_line_matches_V_over_gamma(ff):
    res = simulate(single(ff, {"type": "line", "velocity": [0.6, -0.8]}))
    assert res.status == "ok"
    assert rho_of(res)[-1] == pytest.approx(bounds.line_steady_error(1.0, 5.0),
                                            rel=SIMULATOR_RTOL)


@pytest.mark.parametrize("ff,omega", [("exact", 3.0), ("none", 4.3)])
def test_simulator_circle_matches_closed_form(ff, omega):
    R = 1.0 / omega   # speed 1
    res = simulate(single(ff, {"type": "circle", "radius": R, "omega": omega},
                          duration=15.0, q0=(R, -0.3, 1.5)))
    cf = bounds.circle_steady_state(1.0, omega, 5.0, 5.0, ff == "exact")
    assert rho_of(res)[-1] == pytest.approx(cf.rho, rel=SIMULATOR_RTOL)


def test_adversary_replayed_in_the_simulator_stays_below_the_certificate():
    # The hold-angle adversary (feedback) is integrated here, its path replayed open-loop in
    # the simulator from the same start; the certified d (no ff) must bound both.
    tr = DEFAULT.tracking.__class__(**{**DEFAULT.tracking.__dict__, "feedforward": "none"})
    run = adversary.adversarial_run(tr, 1.0, 0.8603, duration=10.0, n_out=1001)

    def ref(t):
        z = run.dense(t)
        return z[3:].copy(), np.asarray(run.velocity(t))

    params = single("none", {"type": "static"}, duration=10.0, q0=(0.0, 0.0, 0.0))
    params = params.replace(scenario={"dt": 0.005})
    res = simulate(params, reference=ref)
    assert res.status == "ok"
    sim = rho_of(res)
    mine = np.interp(res.t, run.t, run.rho)
    assert np.max(np.abs(sim - mine)) < 1e-3          # the two integrations agree
    cert = certified_bound(tr, 1.0)
    assert cert.status == "pass"
    assert sim.max() <= cert.d
    # and the adversary really reaches the worst circle: the certificate is not vacuous
    assert sim[res.t > 7].max() == pytest.approx(bounds.worst_circle(1.0, 5, 5, False)[0],
                                                 rel=1e-3)


def test_helper_passes_on_a_bounded_line():
    info = tb.assert_tracking_bound_holds(single("exact", {"type": "line",
                                                           "velocity": [0.0, 1.0]}))
    assert info["max_rho_tail"] <= info["d"]
    assert info["max_rho_tail"] == pytest.approx(0.2, rel=SIMULATOR_RTOL)


def test_helper_raises_with_the_numbers_when_the_bound_is_exceeded(monkeypatch):
    params = single("exact", {"type": "line", "velocity": [1.0, 0.0]})
    monkeypatch.setattr(tb, "certified_tracking_bound", lambda p: (0.15, "a bound too small"))
    with pytest.raises(AssertionError, match=r"0\.2.*exceeds the certified bound d = 0\.15"):
        tb.assert_tracking_bound_holds(params)


def test_helper_refuses_a_reference_faster_than_max_speed():
    params = single("exact", {"type": "line", "velocity": [3.0, 0.0], "max_speed": 1.0})
    with pytest.raises(ValueError, match="max_speed"):
        tb.assert_tracking_bound_holds(params)


def test_helper_refuses_a_formation_without_small_gain():
    with pytest.raises(ValueError, match="small-gain"):
        tb.certified_tracking_bound(DEFAULT)


def test_fig4_chirp_error_against_d_of_T():
    T = 10.0
    res = simulate(single("exact", {"type": "chirp"}, duration=T))
    rho = rho_of(res)
    from cno_analysis.tracking.coupled import horizon_bound
    dT = horizon_bound(T, 5.0)
    late = rho[res.t > 1.0]
    assert late.max() <= dT
    # measured 0.988 against d(T) = 4.005 at T = 10 (proofs/tracking.md s. 8): the speed
    # peaks of the chirp are too brief for rho to reach |dP_r/dt| / gamma; not off by 10x
    assert dT / late.max() < 10


@pytest.mark.parametrize("ff,h_star", [("exact", 0.2), ("none", 0.4)])
def test_simulator_sampled_data_confirms_the_largest_stable_period(ff, h_star):
    # tracking.linear predicts h* = 0.2000 (exact ff) and 0.4000 (no ff) for the defaults
    from cno_analysis.tracking import linear

    lin = linear.linearise(DEFAULT.tracking.__class__(
        **{**DEFAULT.tracking.__dict__, "feedforward": ff}), 1.0)
    assert linear.max_stable_sample_period(lin) == pytest.approx(h_star, rel=1e-5)
    out = []
    for h in (round(0.9 * h_star, 2), round(1.1 * h_star, 2)):
        p = single(ff, {"type": "line", "velocity": [1.0, 0.0]}, duration=20.0,
                   q0=(-0.21, 0.01, 0.02)).replace(tracking={"sample_period": h})
        res = simulate(p)
        # the simulator records the held P_d in sampled mode; use the true P_r (= P_d, N = 1)
        rho = np.linalg.norm(res.reference - res.state[:, 0, :2], axis=1)[res.t > 15]
        out.append(np.ptp(rho) + abs(rho.mean() - 0.2))
    assert out[0] < 1e-5          # below h*: settles on the trailing motion rho = V / gamma
    assert out[1] > 1e-2          # above h*: does not
