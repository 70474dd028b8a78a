"""RK4 step limits that ``simulate`` reports (cno_analysis/scenario/step_stability.py, attached to the
simulator's result by the commands), against runs that do and do not settle, and the eigenvalue
against a finite-difference Hessian."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from cno_analysis import params
from cno_analysis.formation.equilibrium import phi_terms
from cno_analysis.scenario import step_stability as ss
from cno_analysis.simulate import simulate

# The Fig. 5 set (static reference) settles at dt = 0.01 and 0.02 (tracking error ~1e-5 after
# 10 s) and not at 0.03 (error ~4: the formation breaks up). Measured, see the module docstring.
SETTLED_RHO = 1e-3
MOVING = params.DEFAULT.replace(
    potential={"c_a": 1.0, "l_a": 0.2, "c_r": 10.0, "l_r": 0.05, "sensing_distance": 2.0},
    formation={"n_robots": 5, "alpha1": 0.5},
    reference={"type": "line", "position": [0.0, 0.0], "velocity": [1.0, 0.0], "max_speed": 1.0},
)


def _run(p, dt, duration):
    r = simulate(p.replace(scenario={"dt": dt, "duration": duration}))
    ss.attach(r)
    return r


@pytest.mark.parametrize("dt, settles", [(0.01, True), (0.03, False)])
def test_static_reference_warning_matches_whether_the_run_settles(dt, settles):
    r = _run(params.DEFAULT, dt, 10.0)
    info = r.summary["step_stability"]
    assert info["regime"] == "static" and info["dt"] == dt
    assert (r.summary["max_tracking_error_final"] < SETTLED_RHO) is settles
    assert info["within_limits"] is settles
    assert bool(r.warnings) is not settles


def test_static_limit_is_above_the_moving_one_where_the_fig5_set_still_settles():
    # dt = 0.02 is 1.8x the moving-reference limit 0.0112 and the run settles: the static
    # regime's projected Hessian is what bounds the step
    r = _run(params.DEFAULT, 0.02, 10.0)
    assert r.summary["max_tracking_error_final"] < SETTLED_RHO
    q = r.state[-1]
    full = ss.largest_eigenvalue(q[:, :2], params.DEFAULT.potential, 0.5, r.reference[-1])
    held = r.summary["step_stability"]["lambda_max"]
    assert held < full
    assert 0.02 > 2.785 / (5 * 0.5 * full)


@pytest.mark.parametrize("fraction", [0.9, 1.1])
def test_moving_reference_warns_exactly_past_the_aligned_limit(fraction):
    # tests/test_closed_loop.py shows the perturbed formation settles at 0.9x this limit and
    # not at 1.1x; here the simulator's own report must say the same
    probe = _run(MOVING, 0.002, 4.0)
    limit = probe.summary["step_stability"]["rk4_dt_limit"]
    assert probe.summary["step_stability"]["regime"] == "moving"
    r = _run(MOVING, fraction * limit, 4.0)
    assert r.summary["step_stability"]["within_limits"] is (fraction < 1)


def test_eigenvalue_matches_a_finite_difference_hessian():
    rng = np.random.default_rng(3)
    P = rng.uniform(-0.6, 0.6, (12, 2))
    pot = params.DEFAULT.potential
    x0 = P.ravel()
    h = 1e-6

    def grad(x):
        return phi_terms(x.reshape(-1, 2), pot, 0.5, (0.0, 0.0), hessian=False).gradient

    H = np.column_stack([(grad(x0 + h * e) - grad(x0 - h * e)) / (2 * h) for e in np.eye(x0.size)])
    H = 0.5 * (H + H.T)
    assert ss.largest_eigenvalue(P, pot, 0.5, (0.0, 0.0)) == pytest.approx(
        np.linalg.eigvalsh(H)[-1], rel=1e-6)
    th = rng.uniform(-np.pi, np.pi, 12)
    Pi = np.zeros_like(H)
    for i, t in enumerate(th):
        v = np.array([np.cos(t), np.sin(t)])
        Pi[2 * i:2 * i + 2, 2 * i:2 * i + 2] = np.outer(v, v)
    assert ss.largest_eigenvalue(P, pot, 0.5, (0.0, 0.0), th) == pytest.approx(
        np.linalg.eigvalsh(Pi @ H @ Pi)[-1], rel=1e-6)


def test_lanczos_branch_agrees_with_the_dense_one(monkeypatch):
    rng = np.random.default_rng(4)
    P = rng.uniform(-1.0, 1.0, (30, 2))
    pot = params.DEFAULT.potential
    dense = ss.largest_eigenvalue(P, pot, 0.5, (0.0, 0.0))
    monkeypatch.setattr(ss, "DENSE_MAX", 10)
    assert ss.largest_eigenvalue(P, pot, 0.5, (0.0, 0.0)) == pytest.approx(dense, rel=1e-7)


def test_single_robot_has_no_formation_limit():
    p = params.DEFAULT.replace(formation={"n_robots": 1})
    info, warnings = ss.step_stability(p, np.zeros((1, 3)), (0.0, 0.0), (0.0, 0.0))
    assert info["rk4_dt_limit"] is None and info["lambda_max"] is None and not warnings
    assert info["heading_dt_limit"] == pytest.approx(2.785293563405282 / p.tracking.k)


def test_heading_mode_limit_warns():
    p = params.DEFAULT.replace(tracking={"k": 400.0}, scenario={"dt": 0.01})
    info, warnings = ss.step_stability(p, np.zeros((1, 3)), (0.0, 0.0), (0.0, 0.0))
    assert not info["within_limits"] and "heading mode" in warnings[0]


def test_cli_prints_the_warning_and_still_writes_the_run(tmp_path):
    f = tmp_path / "big_dt.toml"
    f.write_text("[scenario]\ndt = 0.03\nduration = 2.0\n")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "cno_analysis", "simulate", str(f), "--out",
                        str(out)], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert "warning: scenario.dt = 0.03 exceeds the RK4 stability limit" in r.stderr
    assert "Traceback" not in r.stderr
    assert (out / "summary.json").exists()


@pytest.mark.parametrize("regime_velocity", [(1.0, 0.0), (0.0, 0.0)])
def test_large_swarm_bound_shortcut_is_safe_and_exact_when_it_matters(monkeypatch,
                                                                      regime_velocity):
    # above DENSE_MAX the Gershgorin bound (>= lambda_max) settles a small dt without Lanczos;
    # a dt the bound cannot clear gets the exact eigenvalue
    rng = np.random.default_rng(5)
    q = np.column_stack([rng.uniform(-1.5, 1.5, (40, 2)), rng.uniform(-np.pi, np.pi, 40)])
    p = params.DEFAULT.replace(formation={"n_robots": 40})
    heads = None if regime_velocity[0] else q[:, 2]
    exact = ss.largest_eigenvalue(q[:, :2], p.potential, 0.5, (0.0, 0.0), heads)
    monkeypatch.setattr(ss, "DENSE_MAX", 10)
    small, _ = ss.step_stability(p.replace(scenario={"dt": 1e-4}), q, (0.0, 0.0),
                                 regime_velocity)
    assert small["limit_kind"] == "bound" and small["lambda_max"] is None
    assert small["lambda_max_bound"] >= exact * (1 - 1e-12)
    assert small["within_limits"] and small["rk4_dt_limit"] <= 2.785293563405282 / (
        5 * 0.5 * exact)
    dt = 1.01 * 2.785293563405282 / (5 * 0.5 * exact)     # just past the exact limit
    big, warnings = ss.step_stability(p.replace(scenario={"dt": dt}), q, (0.0, 0.0),
                                      regime_velocity)
    assert big["limit_kind"] == "exact"
    assert big["lambda_max"] == pytest.approx(exact, rel=1e-7)
    assert not big["within_limits"] and warnings


def test_the_simulator_alone_leaves_the_diagnostic_to_attach():
    """simulate() reports no step_stability (it does not run the analyses' code); attach() adds
    it once, its warnings first, and charges its time to output_time_s and wall_time_s."""
    r = simulate(params.DEFAULT.replace(scenario={"dt": 0.03, "duration": 0.31}))
    assert r.summary["step_stability"] is None
    assert len(r.warnings) == 1 and "whole number of steps" in r.warnings[0]
    before = dict(r.summary)
    info = ss.attach(r)
    assert r.summary["step_stability"] is info and not info["within_limits"]
    assert "exceeds the RK4 stability limit" in r.warnings[0] and len(r.warnings) == 2
    assert r.summary["output_time_s"] > before["output_time_s"]
    assert r.summary["wall_time_s"] == pytest.approx(
        r.summary["setup_time_s"] + r.summary["stepping_time_s"] + r.summary["output_time_s"])
    ss.attach(r)
    assert len(r.warnings) == 2


def test_a_duration_that_is_not_a_whole_number_of_steps_is_reported():
    r = _run(params.DEFAULT.replace(formation={"n_robots": 2}), 0.3, 1.0)
    assert r.summary["steps"] == 3
    assert any("ends at t = 0.9" in w for w in r.warnings)
