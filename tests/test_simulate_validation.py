"""Whole runs against closed forms and a second integrator (issue 3, "Validation").

Closed forms (derived in docs/simulator.md, "Validation closed forms"):
- one robot tracking a line at speed V: steady rho = V / gamma;
- a circle of radius R at rate Omega (V = R |Omega|): steady rho = V / sqrt(gamma^2 + Omega^2);
- exact feed-forward: d(dphi)/dt = -k dphi, so dphi(t) = dphi(0) e^{-k t};
- two robots, static reference: the spacing s solves A(s) = 1 / (4 alpha1) with
  A(s) = (c_r/l_r) e^{-s^2/l_r} - (c_a/l_a) e^{-s^2/l_a} (from eq. 10 with rho = 0).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cno_analysis.model import symbolic as sym
from cno_analysis.params import DEFAULT
from cno_analysis.simulate import simulate
from cno_analysis.simulate import tolerances as tol


def rho_of(result):
    return np.hypot(*(result.desired - result.state[..., :2]).transpose(2, 0, 1))


def one_robot(**sections):
    base = dict(formation={"n_robots": 1}, scenario={"initial_state": [[-0.5, 0.3, 1.0]],
                                                     "duration": 10.0, "dt": 0.005})
    for key, value in sections.items():
        base[key] = {**base.get(key, {}), **value}
    return DEFAULT.replace(**base)


@pytest.mark.parametrize("velocity", [(1.0, 0.0), (0.6, -0.8), (2.0, 1.5)])
def test_line_steady_rho_is_v_over_gamma(velocity):
    p = one_robot(reference={"type": "line", "position": [0.0, 0.0], "velocity": list(velocity)})
    r = simulate(p)
    assert r.status == "ok"
    V = math.hypot(*velocity)
    want = V / p.tracking.gamma
    assert abs(rho_of(r)[-1, 0] - want) / want < tol.STEADY_RHO_REL
    assert abs(r.summary["max_tracking_error_final"] - want) / want < tol.STEADY_RHO_REL


@pytest.mark.parametrize("radius,omega", [(1.0, 0.5), (2.0, -1.5), (0.5, 4.0)])
def test_circle_steady_rho(radius, omega):
    p = one_robot(reference={"type": "circle", "center": [0.0, 0.0], "radius": radius,
                             "omega": omega})
    r = simulate(p)
    want = radius * abs(omega) / math.hypot(p.tracking.gamma, omega)
    assert abs(rho_of(r)[-1, 0] - want) / want < tol.STEADY_RHO_REL


def test_exact_feedforward_heading_error_decays_exponentially():
    p = one_robot(reference={"type": "line", "position": [1.0, 1.0], "velocity": [0.4, 0.1]},
                  scenario={"initial_state": [[-1.0, 0.0, -1.0]], "duration": 2.0, "dt": 1e-3})
    r = simulate(p)
    gains = [p.tracking.k, p.tracking.gamma]
    dphi = np.array([float(sym.tracking_law()(r.state[i, 0], r.desired[i, 0], [0, 0], gains,
                                              1)[3]) for i in range(len(r.t))])
    assert abs(dphi[0]) > 1.0  # a real transient, not a trivially small one
    want = dphi[0] * np.exp(-p.tracking.k * r.t)
    assert np.max(np.abs(dphi - want)) < tol.FEEDFORWARD_ABS


def test_without_feedforward_the_decay_is_not_exponential():
    """The same run with feedforward = "none" breaks the law above (so the test can fail)."""
    p = one_robot(reference={"type": "line", "position": [1.0, 1.0], "velocity": [0.4, 0.1]},
                  scenario={"initial_state": [[-1.0, 0.0, -1.0]], "duration": 2.0, "dt": 1e-3},
                  tracking={"feedforward": "none"})
    r = simulate(p)
    gains = [p.tracking.k, p.tracking.gamma]
    dphi = np.array([float(sym.tracking_law()(r.state[i, 0], r.desired[i, 0], [0, 0], gains,
                                              1)[3]) for i in range(len(r.t))])
    assert np.max(np.abs(dphi - dphi[0] * np.exp(-p.tracking.k * r.t))) > 1e3 * tol.FEEDFORWARD_ABS


FORMATION_INIT = [[-1.0, 0.2, 0.3], [0.8, -0.5, 2.0], [0.1, 1.1, -1.0], [0.5, 0.4, 0.0],
                  [-0.6, -0.9, 1.5]]


def formation_run(**scenario):
    # sensing_distance = inf keeps the right-hand side smooth (no cut-off crossings), which
    # the order and integrator comparisons need.
    return DEFAULT.replace(potential={"sensing_distance": math.inf},
                           reference={"type": "line", "position": [0.0, 0.0],
                                      "velocity": [0.5, 0.2]},
                           scenario={"initial_state": FORMATION_INIT, "duration": 1.0,
                                     **scenario})


def test_rk4_is_fourth_order():
    # The run passes within rho ~ 0.04 of a desired point, where d(phi_d)/dt ~ V/rho is fast;
    # the asymptotic regime starts below dt ~ 1e-3 (measured ratios 23, 19, 17.7, ... -> 16).
    dts = (0.001, 0.0005, 0.00025)
    final = [simulate(formation_run(dt=dt)).state[-1] for dt in dts]
    e1 = np.max(np.abs(final[0] - final[1]))
    e2 = np.max(np.abs(final[1] - final[2]))
    lo, hi = tol.RK4_ORDER_RATIO_RANGE
    assert lo < e1 / e2 < hi


def test_rk4_agrees_with_solve_ivp():
    p = formation_run(dt=0.00025)
    a = simulate(p)
    b = simulate(p, integrator="solve_ivp")
    assert a.state.shape == b.state.shape
    assert np.max(np.abs(a.state - b.state)) < tol.RK4_VS_SOLVE_IVP
    assert np.max(np.abs(a.desired - b.desired)) < tol.RK4_VS_SOLVE_IVP


def _static_formation(init, position=(0.0, 0.0)):
    return DEFAULT.replace(reference={"type": "static", "position": list(position)},
                           scenario={"initial_state": init, "duration": 3.0, "dt": 0.005})


def _init(n=8, seed=11):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-1.5, 1.5, n),
                            rng.uniform(-3.0, 3.0, n)])


def test_translation_invariance():
    # A moving reference keeps rho ~ V/gamma away from 0; near rho = 0 the bearing itself is
    # ill-conditioned (a position rounding eps |x| turns it by eps |x| / rho), for any method.
    q = _init()
    shift = np.array([3.0, -7.0])
    line = lambda t: (np.array([0.3 * t, 0.1 * t]), np.array([0.3, 0.1]))  # noqa: E731
    moved_line = lambda t: (line(t)[0] + shift, line(t)[1])  # noqa: E731
    a = simulate(_static_formation(q.tolist()), reference=line)
    moved = q.copy()
    moved[:, :2] += shift
    b = simulate(_static_formation(moved.tolist()), reference=moved_line)
    assert np.max(np.abs(b.state[..., :2] - shift - a.state[..., :2])) < tol.INVARIANCE_ABS
    assert np.max(np.abs(b.state[..., 2] - a.state[..., 2])) < tol.INVARIANCE_ABS


def test_rotation_invariance():
    q = _init()
    ang = 0.9
    R = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    line = lambda t: (np.array([0.3 * t, 0.1 * t]), np.array([0.3, 0.1]))  # noqa: E731
    line_rot = lambda t: (R @ line(t)[0], R @ line(t)[1])  # noqa: E731
    a = simulate(_static_formation(q.tolist()), reference=line)
    rq = q.copy()
    rq[:, :2] = q[:, :2] @ R.T
    rq[:, 2] += ang
    b = simulate(_static_formation(rq.tolist()), reference=line_rot)
    assert np.max(np.abs(b.state[..., :2] - a.state[..., :2] @ R.T)) < tol.INVARIANCE_ABS
    assert np.max(np.abs(b.state[..., 2] - ang - a.state[..., 2])) < tol.INVARIANCE_ABS


def test_permutation_permutes_the_result():
    q = _init(12, seed=12)
    perm = np.random.default_rng(13).permutation(12)
    line = lambda t: (np.array([0.3 * t, 0.1 * t]), np.array([0.3, 0.1]))  # noqa: E731
    a = simulate(_static_formation(q.tolist()), reference=line)
    b = simulate(_static_formation(q[perm].tolist()), reference=line)
    assert np.max(np.abs(b.state - a.state[:, perm])) < tol.INVARIANCE_ABS
    assert a.summary["min_distance"] == pytest.approx(b.summary["min_distance"], abs=1e-12)


def pair_spacing_root(pot, alpha1):
    """Root of A(s) = 1/(4 alpha1) (A decreases from c_r/l_r - c_a/l_a through it)."""
    A = lambda s: (pot.c_r / pot.l_r) * math.exp(-s * s / pot.l_r) \
        - (pot.c_a / pot.l_a) * math.exp(-s * s / pot.l_a)  # noqa: E731
    return brentq(lambda s: A(s) - 1.0 / (4.0 * alpha1), 1e-9, 3.0, xtol=1e-14)


@pytest.mark.parametrize("alpha1", [0.5, 0.3])
def test_two_robots_settle_at_the_eq10_spacing(alpha1):
    p = DEFAULT.replace(formation={"alpha1": alpha1},
                        scenario={"initial_state": [[-0.6, 0.1, 0.5], [0.7, -0.2, 2.5]],
                                  "duration": 20.0, "dt": 0.01})
    r = simulate(p)
    s = float(np.hypot(*(r.state[-1, 0, :2] - r.state[-1, 1, :2])))
    assert abs(s - pair_spacing_root(p.potential, alpha1)) < tol.PAIR_SPACING_ABS
    # the pair's midpoint is the reference point (forces are equal and opposite)
    assert np.max(np.abs(r.state[-1, :, :2].mean(axis=0))) < tol.PAIR_SPACING_ABS
