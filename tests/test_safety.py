"""Collision probability over the start distribution (issue 25): the exact bounds, the
sequential rule and the study, each against an independent computation.

- Clopper-Pearson bounds against scipy.stats.beta and against a bisection on the binomial CDF
  summed with math.comb (no incomplete beta at all);
- the sequential rule's error probabilities computed exactly (dynamic programming over the
  collision count between looks) and by simulating runs of known collision probability;
- the study's worst run replayed with ``simulate``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from cno_analysis.params import DEFAULT
from cno_analysis.safety import collisions as col
from cno_analysis.safety import stats
from cno_analysis.status import FAIL, INCONCLUSIVE, PASS


def _binom_cdf(k: int, n: int, p: float) -> float:
    return math.fsum(math.comb(n, i) * p ** i * (1 - p) ** (n - i) for i in range(k + 1))


def _bisect(f, lo=0.0, hi=1.0, iters=200) -> float:
    """Root of a decreasing f on [lo, hi] by bisection."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 200), frac=st.floats(0, 1), conf=st.floats(0.5, 0.999))
def test_clopper_pearson_against_beta_quantiles_and_the_binomial_cdf(n, frac, conf):
    k = min(n, int(frac * n))
    up = stats.clopper_pearson_upper(k, n, conf)
    lo = stats.clopper_pearson_lower(k, n, conf)
    if k < n:
        assert up == pytest.approx(sps.beta.ppf(conf, k + 1, n - k), rel=1e-9, abs=1e-12)
        # P(Bin(n, p_u) <= k) = 1 - conf, found without any incomplete beta function
        ref = _bisect(lambda p: _binom_cdf(k, n, p) - (1 - conf))
        assert up == pytest.approx(ref, abs=1e-9)
    else:
        assert up == 1.0
    if k > 0:
        assert lo == pytest.approx(sps.beta.ppf(1 - conf, k, n - k + 1), rel=1e-9, abs=1e-12)
        ref = _bisect(lambda p: (1 - conf) - (1 - _binom_cdf(k - 1, n, p)))
        assert lo == pytest.approx(ref, abs=1e-9)
    else:
        assert lo == 0.0
    assert lo <= k / n <= up


@pytest.mark.parametrize("n", [8, 29, 64])
def test_upper_bound_covers_every_p(n):
    """Exact coverage: P(p <= upper(K)) >= confidence for p on a fine grid (K ~ Bin(n, p))."""
    conf = 0.95
    ups = np.array([stats.clopper_pearson_upper(k, n, conf) for k in range(n + 1)])
    for p in np.linspace(0.001, 0.999, 400):
        pmf = sps.binom.pmf(np.arange(n + 1), n, p)
        assert pmf[ups >= p].sum() >= conf - 1e-12


def _exact_outcome_probabilities(p, looks, conf, pmax):
    """P(pass), P(fail) of the sequential rule when each run collides with probability p,
    by dynamic programming over the collision count at each look (no simulation)."""
    dist = {0: 1.0}   # collision count -> probability of reaching this look undecided
    done = 0
    p_pass = p_fail = 0.0
    for m in looks:
        step = m - done
        nxt = {}
        for k, w in dist.items():
            for j in range(step + 1):
                nxt[k + j] = nxt.get(k + j, 0.0) + w * sps.binom.pmf(j, step, p)
        dist = {}
        for k, w in nxt.items():
            d = stats.sequential_decision(k, m, looks, conf, pmax).outcome
            if d == stats.PASS_DECISION:
                p_pass += w
            elif d == stats.FAIL_DECISION:
                p_fail += w
            else:
                dist[k] = w
        done = m
    return p_pass, p_fail


@pytest.mark.parametrize("looks", [(8, 16, 32, 64), (10, 20, 40, 80, 100), (64,)])
@pytest.mark.parametrize("pmax", [0.05, 0.1, 0.2])
def test_sequential_rule_keeps_its_confidence_exactly(looks, pmax):
    conf = 0.95
    for p in (pmax * 1.0001, pmax * 1.2, pmax * 2):       # wrong to pass
        assert _exact_outcome_probabilities(p, looks, conf, pmax)[0] <= 1 - conf
    for p in (pmax * 0.5, pmax * 0.9999, pmax):            # wrong to fail
        assert _exact_outcome_probabilities(p, looks, conf, pmax)[1] <= 1 - conf


def _bernoulli_runner(p, rng):
    def runner(params, seed):
        hit = bool(rng.random() < p)
        return col.RunOutcome(seed, "ok", True, int(hit), 0, 0.05 if hit else 0.2, 1.0, (0, 1))
    return runner


@pytest.mark.parametrize("p, wrong", [(0.12, "pass"), (0.08, "fail")])
def test_study_of_runs_with_known_probability(p, wrong):
    """The study's own loop on simulated runs of known collision probability: the wrong
    decision is at most 1 - confidence often (4000 studies; 3 binomial sigma of slack)."""
    params = DEFAULT.replace(safety={"runs": 64, "first_look": 8, "max_collision_probability": 0.1})
    rng = np.random.default_rng(2026)
    trials = 4000
    wrong_count = sum(col.collision_study(params, runner=_bernoulli_runner(p, rng)).decision.outcome
                      == wrong for _ in range(trials))
    alpha = 1 - params.safety.confidence
    assert wrong_count / trials <= alpha + 3 * math.sqrt(alpha * (1 - alpha) / trials)


def test_study_stops_at_the_first_decisive_look_and_counts_unknowns_conservatively():
    params = DEFAULT.replace(safety={"runs": 64, "first_look": 8})
    always = col.collision_study(params, runner=_bernoulli_runner(1.0, np.random.default_rng(0)))
    assert len(always.runs) == 8 and always.decision.outcome == stats.FAIL_DECISION
    assert [r.seed for r in always.runs] == list(range(params.scenario.seed,
                                                       params.scenario.seed + 8))
    never = col.collision_study(params, runner=_bernoulli_runner(0.0, np.random.default_rng(0)))
    assert len(never.runs) == 64 and never.decision.outcome == stats.PASS_DECISION

    def diverging(p, seed):
        return col.RunOutcome(seed, "diverged", None, 0, 0, 0.3, 1.0, (0, 1))
    unknown = col.collision_study(params, runner=diverging)
    # no run is vouched for: the upper bound treats them all as collisions, the lower as none,
    # and more such runs cannot decide: the study stops at the first look, undecided
    assert unknown.decision.outcome == stats.UNDECIDED and unknown.unknown_runs == 8
    assert unknown.decision.upper == 1.0 and unknown.decision.lower == 0.0
    assert "vouched for" in unknown.stopped


def test_a_fixed_start_is_one_run():
    p = DEFAULT.replace(formation={"n_robots": 2},
                        scenario={"initial_state": [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]})
    study = col.collision_study(p)
    assert study.fixed and len(study.runs) == 1 and study.decision is None


def test_summary_names_the_closest_pair_and_its_time():
    """min_distance_pair and min_distance_time point at a frame where that pair is exactly
    min_distance apart (frames recorded at every step)."""
    from cno_analysis.simulate import simulate

    r = simulate(DEFAULT.replace(scenario={"seed": 3, "duration": 2.0}), record_every=1)
    s = r.summary
    i, j = s["min_distance_pair"]
    k = int(np.argmin(np.abs(r.t - s["min_distance_time"])))
    assert r.t[k] == pytest.approx(s["min_distance_time"], abs=1e-12)
    d = float(np.hypot(*(r.state[k][i, :2] - r.state[k][j, :2])))
    assert d == pytest.approx(s["min_distance"], rel=1e-12)
    # no frame has a closer pair
    P = r.state[:, :, :2]
    closest = min(np.min(np.linalg.norm(P[f][:, None] - P[f][None], axis=-1)
                         + np.eye(P.shape[1]) * 1e9) for f in range(len(r.t)))
    assert closest == pytest.approx(s["min_distance"], rel=1e-12)


def test_check_reports_the_probability_and_a_replayable_worst_run():
    from cno_analysis.check import PROVIDERS, run_check
    from cno_analysis.simulate import simulate

    res = run_check(DEFAULT, providers=[p for p in PROVIDERS if p[0] == "scenario"])
    cp = res.sections["scenario"]["safety"]
    chk = {c.name: c for c in res.checks}["scenario.collisions"]
    assert chk.status == FAIL and cp["decision"] == "fail"     # Fig. 5: every start collides
    assert cp["upper_bound"] == pytest.approx(1.0) and cp["runs"] == cp["looks"][0]
    assert cp["lower_bound"] == pytest.approx(
        stats.clopper_pearson_lower(cp["runs_with_collision"], cp["runs"], cp["look_confidence"]))
    assert cp["stopped_early"] and cp["rate"] == cp["runs_with_collision"] / cp["runs"]
    w = cp["worst"]
    replay = simulate(DEFAULT.replace(scenario={"seed": w["seed"]})).summary
    assert replay["min_distance"] == w["distance"] and replay["min_distance_pair"] == w["pair"]
    assert f"scenario.seed = {w['seed']}" in chk.detail


def test_check_passes_only_on_enough_clean_runs(monkeypatch):
    from cno_analysis.check import scenario_section

    clean = _bernoulli_runner(0.0, np.random.default_rng(0))
    monkeypatch.setattr(col, "run_start", clean)
    p = DEFAULT.replace(formation={"n_robots": 2}, scenario={"duration": 0.5})
    sec = scenario_section.section(p.replace(safety={"runs": 64}))
    assert sec.data["collisions"] == 0           # the file's own run (a real one) is clean
    assert sec.checks[0].status == PASS and sec.data["safety"]["runs"] == 64
    few = scenario_section.section(p.replace(safety={"runs": 20, "first_look": 20}))
    # 0 of 20: the exact upper bound 1 - 0.05^(1/20) = 0.139 > 0.1
    assert few.checks[0].status == INCONCLUSIVE
    assert few.data["safety"]["upper_bound"] == pytest.approx(
        1 - 0.05 ** (1 / 20), rel=1e-9)


def test_one_and_two_workers_give_identical_runs(monkeypatch):
    """Each run depends on its seed alone: the processes change no number."""
    monkeypatch.setattr(col, "POOL_MIN_SECONDS", 0.0)     # use the pool even for short runs
    p = DEFAULT.replace(formation={"n_robots": 6}, scenario={"duration": 1.0},
                        safety={"runs": 16, "first_look": 16})
    serial = col.collision_study(p, workers=1)
    pooled = col.collision_study(p, workers=2)
    assert serial.runs == pooled.runs and serial.decision == pooled.decision
    assert len(serial.runs) == 16


def test_safety_is_a_sweep_analysis_with_the_checks_numbers():
    from cno_analysis.check import scenario_section
    from cno_analysis.params import to_dict
    from cno_analysis.sweep import spec as sweep_spec
    from cno_analysis.sweep.task import evaluate_point

    p = DEFAULT.replace(formation={"n_robots": 4}, scenario={"duration": 1.0},
                        safety={"runs": 16})
    row = evaluate_point(0, "k", to_dict(p), ("safety",), timeout=120.0)
    direct = scenario_section.section(p).data["safety"]
    assert row["safety.upper_bound"] == direct["upper_bound"]
    assert row["safety.rate"] == direct["rate"]
    assert row["status.scenario.collisions"] in ("pass", "fail", "inconclusive")
    with pytest.raises(Exception, match="includes the second"):
        sweep_spec.loads('[sweep]\nanalyses = ["scenario", "safety"]\n[axes]\n'
                         '"potential.c_r" = [1.0, 2.0]\n')


@pytest.mark.parametrize("section, field", [
    ({"runs": 0}, "safety.runs"), ({"runs": 1.5}, "safety.runs"),
    ({"first_look": 100}, "safety.first_look"), ({"confidence": 1.0}, "safety.confidence"),
    ({"confidence": 0.2}, "safety.confidence"),
    ({"max_collision_probability": 0.0}, "safety.max_collision_probability"),
    ({"max_collision_probability": float("nan")}, "safety.max_collision_probability"),
    ({"rns": 5}, "safety.rns")])
def test_bad_safety_fields_are_refused_by_name(section, field):
    from cno_analysis.errors import ParameterError

    with pytest.raises(ParameterError) as info:
        DEFAULT.replace(safety=section)
    assert info.value.field == field
