"""The ``scenario`` section of ``check`` (cno_analysis/scenario/run.py): the file's own run,
judged for collisions, with the count re-measured from the recorded trajectory."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cno_analysis import params
from cno_analysis.check import scenario_section
from cno_analysis.simulate import simulate
from cno_analysis.status import FAIL, INCONCLUSIVE, PASS

H_STABLE = params.load(Path(__file__).parents[1] / "reports" / "sources" / "h_stable.toml")


def _colliding_pairs(state, need):
    """Pairs closer than ``need`` in any recorded frame, by brute force over all pairs."""
    pairs = set()
    for frame in state:
        d = np.linalg.norm(frame[:, None, :2] - frame[None, :, :2], axis=-1)
        i, j = np.nonzero(np.triu(d < need, 1))
        pairs.update(zip(i.tolist(), j.tolist()))
    return pairs


def test_fig5_transient_collisions_fail_the_gate_and_match_the_trajectory():
    sec = scenario_section.section(params.DEFAULT)
    assert [c.status for c in sec.checks] == [FAIL]
    # every step is recorded at N = 20, so brute force over the frames sees what the
    # simulator's metrics saw
    r = simulate(params.DEFAULT)
    assert r.state.shape[0] == r.summary["steps"] + 1
    pairs = _colliding_pairs(r.state, 2 * params.DEFAULT.formation.robot_radius)
    assert pairs and sec.data["collisions"] == len(pairs)


def test_the_passing_set_runs_without_collisions():
    sec = scenario_section.section(H_STABLE)
    assert [c.status for c in sec.checks] == [PASS]
    assert sec.data["collisions"] == 0 and sec.data["step_stability"]["within_limits"]


def test_a_step_beyond_the_rk4_limit_is_not_evidence():
    # dt = 0.02 exceeds the static-reference limit 0.016 of the passing set's formation
    sec = scenario_section.section(H_STABLE.replace(scenario={"dt": 0.02}))
    assert sec.data["collisions"] == 0
    assert [c.status for c in sec.checks] == [INCONCLUSIVE]
    assert "exceeds the RK4 stability limit" in sec.checks[0].detail


def test_a_run_too_large_for_check_is_inconclusive_without_simulating(monkeypatch):
    import cno_analysis.simulate as sim_pkg

    monkeypatch.setattr(sim_pkg, "simulate", lambda *a, **k: (_ for _ in ()).throw(
        AssertionError("must not simulate")))
    p = params.DEFAULT.replace(formation={"n_robots": 2000})
    sec = scenario_section.section(p)
    assert [c.status for c in sec.checks] == [INCONCLUSIVE] and not sec.data["simulated"]
