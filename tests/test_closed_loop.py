"""The coupled-loop certificate (cno_analysis/check/formation_section.py) against the simulator.

The certificate predicts (proofs/formation.md s. 7): with exact feed-forward the equilibrium
formation of (eq. 10) translates rigidly behind a reference moving at speed W, every robot's
tracking error settling at W/gamma, and nearby formations converge to it. The simulator
(cno_analysis/simulate, which never sees the certificate) is the witness.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cno_analysis import closed_loop, params
from cno_analysis.check.formation_section import assess_closed_loop, formation_section
from cno_analysis.simulate import simulate
from cno_analysis.status import FAIL, INCONCLUSIVE, PASS

# A short-range H-stable set (c_r l_r = 0.5 < c_a l_a = 0.2 is false: 10*0.05 = 0.5 >= 0.2).
SCALABLE = params.DEFAULT.replace(
    potential={"c_a": 1.0, "l_a": 0.2, "c_r": 10.0, "l_r": 0.05, "sensing_distance": 2.0},
    formation={"n_robots": 5, "alpha1": 0.5},
    reference={"type": "line", "position": [0.0, 0.0], "velocity": [1.0, 0.0], "max_speed": 1.0},
)
# dt = 0.005: the stiffest transverse mode decays at gamma alpha1 lambda_max = 5 * 0.5 * 133 =
# 332/s, and RK4 is stable only for dt * 332 < 2.785 (dt = 0.01 is unstable: the heading and
# spacing errors then grow from round-off). Along the rigid motion the rates are gamma = 5, and
# RK4's global error (5 dt)^4 ~ 4e-7 of the transient bounds the mismatch.
RIGID_ATOL = 1e-6
# Convergence from a perturbed start: the slowest transverse mode decays at gamma alpha1
# lambda_min; the horizon below makes e^{-rate T} < 1e-6 times the 0.03 perturbation.
PERTURBED_ATOL = 1e-4


def _pair_distances(P):
    d = P[:, None, :] - P[None, :, :]
    iu = np.triu_indices(len(P), 1)
    return np.linalg.norm(d, axis=-1)[iu]


def _equilibrium(p):
    section = formation_section(p)
    assert section.data["status"] == "converged" and section.data["stable"]
    return section, np.asarray(section.data["positions"])


def test_certificate_passes_for_a_stable_unsaturated_formation():
    section, _ = _equilibrium(SCALABLE)
    check, info = assess_closed_loop(SCALABLE, section.data)
    # the rigid translation's error is one robot's: the certified single-robot d, which covers
    # a reference reversing through the robots (not W/gamma = 0.2, which needs no pass)
    from cno_analysis.tracking.analysis import certified_bound

    d = certified_bound(SCALABLE.tracking, SCALABLE.reference.max_speed).d
    assert check.status == PASS and info["tracking_bound"] == d and d >= 0.2535


@pytest.mark.parametrize("change, reason", [
    ({"tracking": {"feedforward": "none"}}, "feed-forward"),
    ({"tracking": {"v_max": 0.5}}, "saturate"),
    ({"tracking": {"sample_period": 0.001}}, "sampled"),   # below the 0.006 limit
    ({"obstacles": [{"type": "circle", "center": [5, 5], "radius": 0.1}]}, "obstacles"),
    ({"leader": {"enabled": True}}, "leader"),
])
def test_certificate_refuses_outside_its_assumptions(change, reason):
    p = SCALABLE.replace(**change)
    section, _ = _equilibrium(p)
    check, info = assess_closed_loop(p, section.data)
    assert check.status == INCONCLUSIVE
    assert any(reason in r for r in info["local_conditions_unmet"])


def test_saddle_fails_and_a_degenerate_or_unresolved_minimum_is_inconclusive():
    # a saddle: the gradient flow leaves it; a zero or unresolved smallest eigenvalue leaves
    # the second-order test undecided (a quartic minimum is stable, not asymptotically)
    section, _ = _equilibrium(SCALABLE)
    saddle = {**section.data, "stable": False, "stability": "saddle"}
    assert assess_closed_loop(SCALABLE, saddle)[0].status == FAIL
    for kind in ("degenerate", "unresolved"):
        data = {**section.data, "stable": False, "stability": kind, "stability_evidence": "x"}
        assert assess_closed_loop(SCALABLE, data)[0].status == INCONCLUSIVE


def test_simulated_formation_translates_rigidly_at_the_predicted_lag():
    """Start on the rigid manifold with lag e(0) = (0.5, 0) behind every desired point.

    Closed form along it: e' = -gamma e + dP_r/dt, so rho_i(t) = W/gamma + (0.5 - W/gamma)
    e^{-gamma t} for every robot, and the pair distances never change. (Starting with e = 0
    would put every robot on its target, where the bearing atan2 is undefined: see
    docs/simulator.md.)
    """
    section, P = _equilibrium(SCALABLE)
    lag = 0.5
    state = [[x - lag, y, 0.0] for x, y in P]      # headings along the reference velocity
    p = SCALABLE.replace(scenario={"initial_state": state, "duration": 4.0, "dt": 0.005})
    r = simulate(p)
    assert r.status == "ok"
    rho = np.linalg.norm(r.desired - r.state[:, :, :2], axis=-1)
    W, gamma = 1.0, SCALABLE.tracking.gamma
    expected = W / gamma + (lag - W / gamma) * np.exp(-gamma * r.t)
    assert np.abs(rho - expected[:, None]).max() <= RIGID_ATOL
    ref = _pair_distances(P)
    for frame in r.state[:: 20]:
        assert np.abs(_pair_distances(frame[:, :2]) - ref).max() <= RIGID_ATOL


def test_perturbed_formation_converges_to_the_equilibrium_shape():
    section, P = _equilibrium(SCALABLE)
    rate = SCALABLE.tracking.gamma * SCALABLE.formation.alpha1 * section.data["spectrum"]["min_eigenvalue"]
    horizon = min(60.0, 5.0 + math.log(0.03 / 1e-6) / rate)
    rng = np.random.default_rng(1)
    start = P + rng.uniform(-0.03, 0.03, P.shape)
    state = [[x, y, h] for (x, y), h in zip(start, rng.uniform(-math.pi, math.pi, len(P)))]
    p = SCALABLE.replace(scenario={"initial_state": state, "duration": horizon, "dt": 0.005})
    r = simulate(p)
    assert r.status == "ok"
    final = r.state[-1, :, :2]
    assert np.abs(_pair_distances(final) - _pair_distances(P)).max() <= PERTURBED_ATOL


def test_rk4_stability_constant_is_the_real_axis_boundary():
    z = -closed_loop.RK4_REAL_STABILITY
    assert abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("fraction, converges", [(0.9, True), (1.1, False)])
def test_rk4_step_limit_against_simulation(fraction, converges):
    """Below 2.785 / (gamma alpha1 lambda_max) a perturbed formation settles in the simulator's
    RK4; above it the stiffest mode stops converging (it oscillates at the 1e-3 level)."""
    section, P = _equilibrium(SCALABLE)
    limit = closed_loop.step_limits(SCALABLE, section.data)["rk4_dt_limit"]
    rng = np.random.default_rng(2)
    start = P + rng.uniform(-0.01, 0.01, P.shape)
    lag = 0.3   # start behind the desired points, headings aligned, so rho stays away from 0
    state = [[x - lag, y, 0.0] for x, y in start]
    p = SCALABLE.replace(scenario={"initial_state": state, "duration": 3.0,
                                   "dt": fraction * limit})
    r = simulate(p)
    err = np.abs(_pair_distances(r.state[-1, :, :2]) - _pair_distances(P)).max()
    if converges:
        assert r.status == "ok" and err <= 1e-4
    else:
        assert r.status != "ok" or err > 1e-3
