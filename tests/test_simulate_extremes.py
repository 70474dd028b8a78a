"""Valid parameters at the ends of the float range (found by fuzzing the command line): the
simulator runs or stops with its one line, its summary stays valid JSON, never a traceback."""

from __future__ import annotations

import json
import math

import numpy as np

from cno_analysis import step_stability
from cno_analysis.params import DEFAULT
from cno_analysis.simulate import simulate

from .test_cli import run


def _short(**sections):
    base = {"scenario": {"duration": 0.1}}
    for key, value in sections.items():
        base.setdefault(key, {}).update(value)
    return DEFAULT.replace(**base)


def _summary_json(result):
    step_stability.attach(result)
    return json.loads(json.dumps(result.summary, allow_nan=False))


def test_a_sensing_distance_past_1e154_senses_every_pair_as_inf_does():
    # s_d ** 2 overflowed in Python (OverflowError); s_d * s_d is inf, so the compiled scan
    # senses every pair, exactly as for s_d = inf
    huge = simulate(_short(potential={"sensing_distance": 1e300}, formation={"n_robots": 3}))
    inf = simulate(_short(potential={"sensing_distance": math.inf}, formation={"n_robots": 3}))
    assert huge.status == "ok"
    np.testing.assert_array_equal(huge.state, inf.state)
    _summary_json(huge)


def test_a_huge_robot_radius_on_one_robot_runs():
    r = simulate(_short(formation={"robot_radius": 1e200},
                        scenario={"initial_state": [[0.0, 0.0, 0.0]]}))
    assert r.status == "ok"
    _summary_json(r)


def test_a_vanishing_heading_gain_gives_no_heading_limit_rather_than_inf():
    r = simulate(_short(tracking={"k": 1e-310}, formation={"n_robots": 2}))
    s = _summary_json(r)
    assert s["step_stability"]["heading_dt_limit"] is None   # 2.785 / k overflows


def test_a_diverged_run_keeps_its_last_good_state_once_and_says_which():
    # k = gamma = 1e4 at dt = 0.01: the first step already leaves the divergence box
    r = simulate(_short(tracking={"k": 1e4, "gamma": 1e4}, formation={"n_robots": 2}))
    assert r.status == "diverged" and r.failed_step == 1
    assert r.t.tolist() == [0.0]                       # the initial frame, not twice
    assert "kept the states up to step 0 (t = 0)" in r.message
    s = _summary_json(r)
    assert s["steps"] == 0 and s["duration"] == 0.0
    # the last 10 % of the run as kept is its one state: rho there, not 0
    rho0 = np.hypot(*(r.desired[0] - r.state[0, :, :2]).T).max()
    assert s["max_tracking_error_final"] == rho0 > 1.0
    assert s["step_stability"] is not None and not s["step_stability"]["within_limits"]


def test_a_repulsion_length_below_the_normal_range_diverges_with_one_line(tmp_path):
    # 1 / l_r = inf: the forces are NaN at once; the step-size diagnostic cannot be computed
    f = tmp_path / "s.toml"
    f.write_text("[potential]\nl_r = 1e-310\n[formation]\nn_robots = 3\n"
                 "[scenario]\nduration = 0.2\n")
    p = run("simulate", str(f), "--out", str(tmp_path / "out"))
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert "diverged" in p.stderr and "could not be computed" in p.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["max_tracking_error_final"] is None and s["step_stability"]["lambda_max"] is None
