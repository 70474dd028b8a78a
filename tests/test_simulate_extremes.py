"""Valid parameters at the ends of the float range (found by fuzzing the command line): the
simulator runs or stops with its one line, its summary stays valid JSON, never a traceback."""

from __future__ import annotations

import json
import math

import numpy as np

from cno_analysis.scenario import step_stability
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


def test_the_divergence_test_flags_exactly_the_first_unbounded_or_non_finite_robot():
    """``bad_robot`` (after every step): its fast path (every component within the bound) and
    its exact path against the definition, on random states with headings past the bound
    (not divergence: only positions are bounded), NaN, inf and positions on the bound."""
    from cno_analysis.simulate import tolerances as tol
    from cno_analysis.simulate.loop import bad_robot

    bound = tol.DIVERGENCE_BOUND
    rng = np.random.default_rng(5)
    specials = [np.nan, np.inf, -np.inf, bound, -bound, np.nextafter(bound, np.inf),
                -np.nextafter(bound, np.inf), 1e300]
    for trial in range(400):
        n = int(rng.integers(1, 40))
        q = rng.normal(0.0, 10.0, (n, 3))
        for _ in range(int(rng.integers(0, 4))):
            q[rng.integers(n), rng.integers(3)] = specials[rng.integers(len(specials))]
        bad = ~np.isfinite(q).all(axis=1) | (np.abs(q[:, :2]) > bound).any(axis=1)
        want = int(np.flatnonzero(bad)[0]) if bad.any() else -1
        assert bad_robot(q) == want, q
    assert bad_robot(np.zeros((0, 3))) == -1


def test_the_collision_keys_are_merged_as_np_unique_merges_them():
    """``unique_sorted`` (the colliding pairs' merge) against ``np.unique`` on random
    concatenations of sorted key arrays, duplicates, empty ones and one key."""
    from cno_analysis.simulate.metrics import unique_sorted

    rng = np.random.default_rng(8)
    for trial in range(300):
        parts = [np.sort(rng.integers(0, int(rng.integers(1, 10**6)), int(rng.integers(0, 50))))
                 for _ in range(int(rng.integers(0, 6)))]
        keys = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
        got = unique_sorted(keys.astype(np.int64))
        assert got.dtype == np.int64 and np.array_equal(got, np.unique(keys))
    assert unique_sorted(np.array([7], dtype=np.int64)).tolist() == [7]
