"""Closed-form steady errors (proofs/tracking.md s. 2-3) against two integrations of the CasADi
closed loop: scipy's DOP853 (integrate_target) and CVODES (fast_run)."""

import dataclasses
import math

import numpy as np
import pytest

from cno_analysis.params import DEFAULT
from cno_analysis.tracking import adversary as adv
from cno_analysis.tracking import bounds
from cno_analysis.tracking.tolerances import STEADY_RTOL


def tracking(ff, k=5.0, g=5.0):
    return dataclasses.replace(DEFAULT.tracking, feedforward=ff, k=k, gamma=g)


@pytest.mark.parametrize("ff", ["exact", "none"])
@pytest.mark.parametrize("V", [0.3, 1.0, 2.5])
def test_line_trails_at_V_over_gamma(ff, V):
    tr = tracking(ff)
    run = adv.integrate_target(tr, adv.line_target(V, heading=0.7), (-0.5, 0.4, -1.0), 12.0,
                               n_out=301)
    assert run.limsup_rho() == pytest.approx(bounds.line_steady_error(V, tr.gamma),
                                             rel=STEADY_RTOL)
    assert run.limsup_dphi() <= 1e-5


@pytest.mark.parametrize("omega", [0.5, 2.0, 6.0])
def test_circle_with_feedforward(omega):
    tr = tracking("exact", k=4.0, g=3.0)
    V = 1.3
    cf = bounds.circle_steady_state(V, omega, tr.k, tr.gamma, True)
    assert cf.rho == pytest.approx(V / math.hypot(3.0, omega), rel=1e-15)
    run = adv.integrate_target(tr, adv.circle_target(V, omega), (0.0, -0.5, 0.3), 12.0,
                               n_out=301)
    assert run.limsup_rho() == pytest.approx(cf.rho, rel=STEADY_RTOL)
    assert np.min(run.rho[run.t > 8.4]) == pytest.approx(cf.rho, rel=STEADY_RTOL)  # steady


@pytest.mark.parametrize("omega", [1.0, 4.3, 9.0])
def test_circle_without_feedforward(omega):
    tr = tracking("none")
    cf = bounds.circle_steady_state(1.0, omega, tr.k, tr.gamma, False)
    assert cf.exists and cf.dphi == pytest.approx(omega / tr.k, rel=1e-15)
    run = adv.fast_run(tr, "circle", 1.0, omega, duration=20.0)
    assert run.limsup_rho() == pytest.approx(cf.rho, rel=STEADY_RTOL)
    assert run.dphi[-1] == pytest.approx(cf.dphi, rel=STEADY_RTOL)


def test_circle_without_feedforward_has_no_steady_state_above_k_pi():
    tr = tracking("none")
    omega = 1.1 * tr.k * math.pi
    assert not bounds.circle_steady_state(1.0, omega, tr.k, tr.gamma, False).exists
    run = adv.fast_run(tr, "circle", 1.0, omega, duration=20.0)
    tail = run.t > 14.0
    # |w| = k |dphi| <= k pi < Omega: the heading slips, dphi sweeps through (-pi, pi]
    assert np.ptp(run.dphi[tail]) > 3.0
    assert np.ptp(run.rho[tail]) > 1e-3


def test_worst_circle_is_the_grid_maximum():
    rho, om = bounds.worst_circle(1.0, 5.0, 5.0, False)
    grid = np.linspace(1e-3, 5 * math.pi - 1e-3, 20001)
    brute = max(bounds.circle_steady_state(1.0, w, 5.0, 5.0, False).rho for w in grid)
    assert brute <= rho <= brute * (1 + 1e-6)
    assert rho > 1.7 * 1.0 / 5.0   # without feed-forward the circle beats the line by > 70 %


def test_adversary_reaches_the_worst_circle():
    # The hold-angle adversary's equilibria are the circle steady states (proofs s. 6).
    tr = tracking("none")
    rho, om = bounds.worst_circle(1.0, tr.k, tr.gamma, False)
    run = adv.fast_run(tr, "adversary", 1.0, om / tr.k, duration=20.0)
    assert run.limsup_rho() == pytest.approx(rho, rel=STEADY_RTOL)
    # and it can hold |dphi| near pi: no heading bound without feed-forward
    far = adv.fast_run(tr, "adversary", 1.0, 3.0, duration=20.0)
    assert far.limsup_dphi() == pytest.approx(3.0, abs=1e-4)


def test_two_integrators_agree_on_the_adversary():
    tr = tracking("none")
    a = adv.fast_run(tr, "adversary", 1.0, 0.9, duration=10.0, q0=(0.0, 0.0, 0.0),
                     P0=(0.1, 0.0), n_out=201)
    b = adv.adversarial_run(tr, 1.0, 0.9, duration=10.0, n_out=201)
    np.testing.assert_allclose(a.rho, b.rho, rtol=1e-5, atol=1e-7)


def test_the_passthrough_integration_gives_up_on_a_vanishing_heading_gain():
    # k / gamma = 2e-41: LSODA's steps shrink without end; the work cap ends it with a reason
    # (check then reports the tracking analysis inconclusive instead of hanging)
    from cno_analysis.tracking import bounds
    with pytest.raises(RuntimeError, match="did not finish within"):
        bounds.passthrough_worst_case(1e-40, 5.0)
