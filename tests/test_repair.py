"""``cno-analysis repair`` (issue 15): the nearest parameter set that passes ``check``.

Each expensive repair runs once per module (fixtures) and several tests read it. The final
word is ``check``'s, so every "found" result is re-checked here by an independent
``run_check`` of the returned set.
"""

from __future__ import annotations

import json
import math
import os
import stat

import numpy as np
import pytest

import cno_analysis
from cno_analysis import cli
from cno_analysis.check import PROVIDERS, run_check
from cno_analysis.params import DEFAULT, load, loads, to_dict
from cno_analysis.repair import DEFAULT_FREE, log_distance, repaired_toml
from cno_analysis.repair.search import initial_min_distance

#: The issue's case: the Fig. 5 set with the default free fields (its random start is drawn
#: without overlaps, ``scenario.redraw_overlaps``).
FIG5_FREE = list(DEFAULT_FREE)

#: The literal independent draw of the Fig. 5 start: two robots 0.0547 apart (< 2
#: robot_radius = 0.1) at t = 0, which no controller field changes.
FIG5_LITERAL = DEFAULT.replace(scenario={"redraw_overlaps": False})


def _flat(params) -> dict:
    out = {}
    for section, table in to_dict(params).items():
        if isinstance(table, dict):
            for key, value in table.items():
                out[f"{section}.{key}"] = value
        else:
            out[section] = table
    return out


@pytest.fixture(scope="module")
def fig5_repair():
    return cno_analysis.repair(DEFAULT, free=FIG5_FREE)


def h_only_set():
    """Fails only H-stability: l_r = 0.2 < l_a = 1, c_r l_r = 0.9 < c_a l_a = 1 (the rest as
    reports/sources/h_stable.toml, which passes). Its start is fixed, the seed-3 draw of that
    file's region given as ``initial_state``, so ``scenario.collisions`` is one run (the
    collision probability over random starts is tests/test_safety.py's subject)."""
    import numpy as np

    from cno_analysis.simulate.initial import initial_state

    drawn = DEFAULT.replace(scenario={"seed": 3, "initial_region": [-4.0, 4.0, -4.0, 4.0]})
    seeds = np.random.SeedSequence(3).spawn(2)    # the simulator's start seed (simulate/loop.py)
    q0 = initial_state(drawn, np.random.default_rng(seeds[0]))
    return drawn.replace(potential={"c_r": 4.5, "l_r": 0.2, "sensing_distance": 4.0},
                         scenario={"initial_state": q0.tolist()})


@pytest.fixture(scope="module")
def h_only_cli(tmp_path_factory):
    d = tmp_path_factory.mktemp("repair_h")
    src = d / "h_only.toml"
    src.write_text(cno_analysis.params.to_toml(h_only_set()))
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cli.main(["repair", str(src), "--free", "c_r", "--json"])
    return rc, json.loads(buf.getvalue())


# ----------------------------------------------------------------------------- Fig. 5


@pytest.mark.xfail(strict=True, reason="issue 25 item 5, open: under the collision-probability "
                   "gate repair does not yet find a Fig. 5 repair whose seeded starts pass")
def test_fig5_is_repaired_to_a_set_that_passes_check(fig5_repair):
    assert fig5_repair.found, fig5_repair.reason
    assert fig5_repair.check.verdict == "pass"
    # independent of the loop's own verification: check the returned set afresh
    assert run_check(fig5_repair.params).verdict == "pass"


def test_fig5_repair_moves_no_fixed_field(fig5_repair):
    before, after = _flat(DEFAULT), _flat(fig5_repair.params)
    moved = {k for k in before if before[k] != after[k]}
    assert moved, "a failing set cannot pass unchanged"
    assert moved <= set(FIG5_FREE), moved - set(FIG5_FREE)
    assert set(fig5_repair.changes) == moved


def test_fig5_repair_satisfies_the_analytic_rules(fig5_repair):
    # closed forms of proofs/scalability.md and proofs/theorem1.md, from the numbers alone
    p = fig5_repair.params.potential
    assert p.l_r < p.l_a and p.c_r * p.l_r >= p.c_a * p.l_a
    r_star = math.sqrt(p.l_a * p.l_r * math.log(p.c_r * p.l_a / (p.c_a * p.l_r))
                       / (p.l_a - p.l_r))
    assert r_star < p.sensing_distance
    # the distance is the documented sum of squared log-ratios over the changed fields
    total = 0.0
    for name, (old, new) in fig5_repair.changes.items():
        if name == "scenario.initial_region":
            old, new = old[1] - old[0], new[1] - new[0]
        total += math.log(new / old) ** 2
    assert fig5_repair.distance == pytest.approx(total, rel=1e-12)


def test_an_overlapping_start_with_default_free_fields_is_refused_with_the_reason():
    res = cno_analysis.repair(FIG5_LITERAL)
    assert not res.found
    assert "t = 0" in res.reason and "scenario.initial_region" in res.reason
    assert res.check.verdict == "fail"
    assert res.params == FIG5_LITERAL


@pytest.mark.parametrize("params", [DEFAULT, FIG5_LITERAL], ids=["redrawn", "literal"])
def test_initial_min_distance_is_the_simulators_first_sample(params):
    from cno_analysis.simulate import simulate

    run = simulate(params.replace(scenario={"duration": 0.02}))
    assert initial_min_distance(params) == pytest.approx(float(run.min_distance_t[0]),
                                                         rel=1e-12)
    # the literal draw overlaps at t = 0, the redrawn one does not
    assert (initial_min_distance(params) >= 2 * params.formation.robot_radius) \
        == params.scenario.redraw_overlaps


# ----------------------------------------------------------------------------- H-stability


def test_h_only_set_fails_only_h_stability():
    failing = [c.name for c in run_check(h_only_set()).checks if c.status != "pass"]
    assert failing == ["scalability.h_stability"]


def test_h_stability_repair_of_c_r_is_within_5_percent_of_the_minimum(h_only_cli):
    rc, out = h_only_cli
    assert rc == 0 and out["found"] is True
    assert out["schema"] == "cno-analysis/repair/1"
    assert set(out) >= {"schema", "found", "distance", "changes", "params", "check"}
    assert list(out["changes"]) == ["potential.c_r"]
    pot = out["params"]["potential"]
    c_min = pot["c_a"] * pot["l_a"] / pot["l_r"]   # c_r l_r >= c_a l_a (proofs/scalability.md)
    assert c_min <= pot["c_r"] <= 1.05 * c_min
    assert out["check"]["verdict"] == "pass"
    assert out["check"]["scalability"]["h_stable"] is True
    assert out["distance"] == pytest.approx(math.log(pot["c_r"] / 4.5) ** 2, rel=1e-12)


# ----------------------------------------------------------------------------- impossible


def test_unreachable_spacing_exits_1_with_the_reason(tmp_path, capsys):
    grid = [[3.0 * (i % 5), 3.0 * (i // 5), 0.0] for i in range(20)]
    text = cno_analysis.params.to_toml(load("reports/sources/h_stable.toml").replace(
        formation={"robot_radius": 0.6}, scenario={"initial_state": grid}))
    src = tmp_path / "big_robots.toml"
    src.write_text(text)
    out = tmp_path / "closest.toml"
    old_mask = os.umask(0o022)
    try:
        rc = cli.main(["repair", str(src), "--free", "formation.alpha1", "--out", str(out)])
    finally:
        os.umask(old_mask)
    printed = capsys.readouterr()
    # --out is written through a temporary name, yet with the mode a plain open would give
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert rc == 1
    assert "2 robot_radius = 1.2" in printed.out and "no passing set found" in printed.out
    assert "formation.safe_separation" in printed.out
    # the closest candidate is still written, readable, with the reason in its header
    assert "NOT A PASSING SET" in out.read_text()
    assert loads(out.read_text()).formation.robot_radius == 0.6


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("argv, field", [
    (["--free", "potential.cr"], "--free"),
    (["--free", "formation.n_robots"], "--free"),
    (["--fix", "potential.nope"], "--fix"),
    (["--free", "c_r", "--fix", "potential.c_r"], "--fix"),
    (["--max-d", "0"], "--max-d"),
    (["--max-d", "nan"], "--max-d"),
    (["--free", ""], "--free"),
])
def test_bad_input_exits_2_with_one_line(argv, field, capsys):
    rc = cli.main(["repair", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith(f"cno-analysis repair: {field}")
    assert "Traceback" not in err


def test_bad_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[potential]\nl_r = -0.1\n")
    assert cli.main(["repair", str(bad)]) == 2
    assert capsys.readouterr().err == "cno-analysis repair: potential.l_r: must be > 0, got -0.1\n"


# ----------------------------------------------------------------------------- pieces


def test_log_distance_is_the_sum_of_squared_log_ratios():
    new = DEFAULT.replace(potential={"c_r": 2.0, "l_r": 0.05})
    w = {"potential.c_r": 1.0, "potential.l_r": 3.0, "tracking.k": 1.0}
    expected = math.log(2.0) ** 2 + 3.0 * math.log(0.5) ** 2
    assert log_distance(DEFAULT, new, w) == pytest.approx(expected, rel=1e-15)
    assert log_distance(DEFAULT, DEFAULT, w) == 0.0


def test_repaired_toml_reads_back_and_comments_each_change():
    new = DEFAULT.replace(potential={"c_r": 12.5})
    text = repaired_toml(new, {"potential.c_r": [1.0, 12.5]}, ["header line"])
    assert loads(text) == new
    commented = [ln for ln in text.splitlines() if "# repaired:" in ln]
    assert commented == ["c_r = 12.5  # repaired: 1.0 -> 12.5"]
    assert text.startswith("# header line\n")


def test_the_module_is_the_api():
    import cno_analysis.repair as mod

    assert callable(cno_analysis.repair) and cno_analysis.repair is mod
    assert mod.repair.__name__ == "repair"


def test_fixed_only_conditions_are_refused_without_solving():
    res = cno_analysis.repair(DEFAULT, free="formation.alpha1")
    assert not res.found and "scalability.h_stability" in res.reason
    assert res.check_calls == 1 and res.rounds == []
    assert np.isfinite(res.distance) and res.distance == 0.0


# ----------------------------------------------------------------------------- --max-d


def test_max_d_is_met_through_the_linear_scaling_in_gamma(capsys, tmp_path):
    # h_stable.toml passes check with d = d0 (k = gamma = 5); d = (W/gamma) g(k/gamma), so with
    # k/gamma held the nearest gains for d <= 0.2 are gamma = 5 d0 / (0.2 (1 - margin)); its
    # start is fixed here (h_only_set's), so each check simulates one run, not 128
    fixed = load("reports/sources/h_stable.toml").replace(
        scenario={"initial_state": h_only_set().scenario.initial_state})
    src = tmp_path / "h_stable_fixed_start.toml"
    src.write_text(cno_analysis.params.to_toml(fixed))
    src = str(src)
    d0 = run_check(load(src), providers=[p for p in PROVIDERS if p[0] == "tracking"]
                   ).sections["tracking"]["d"]
    assert d0 > 0.2
    rc = cli.main(["repair", src, "--free", "tracking.k,tracking.gamma", "--max-d", "0.2",
                   "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["found"]
    tr = out["params"]["tracking"]
    assert tr["k"] == pytest.approx(tr["gamma"], rel=1e-9)
    assert out["check"]["tracking"]["d"] <= 0.2
    # the certificate proved afresh at the new gains scales as 1/gamma (tolerance: the
    # interval proof rounds d up by at most ~1e-9 relative; the LP certificates differ by <1%)
    assert out["check"]["tracking"]["d"] == pytest.approx(d0 * 5.0 / tr["gamma"], rel=1e-2)
    assert 5.0 * d0 / 0.2 <= tr["gamma"] <= 1.05 * 5.0 * d0 / 0.2


def test_a_section_name_frees_its_repairable_fields():
    from cno_analysis.repair.fields import resolve_free

    free = resolve_free(DEFAULT, "potential", "potential.sensing_distance")
    assert free == ["potential.c_a", "potential.l_a", "potential.c_r", "potential.l_r"]


# ----------------------------------------------------------------------------- report


def test_report_section_says_why_the_default_free_fields_cannot_repair_an_overlapping_start():
    from cno_analysis.repair.report_section import nearest_passing_set

    from cno_analysis.repair.search import _cached_check

    chk = _cached_check(FIG5_LITERAL)   # the check the refusal test above computed already
    out = nearest_passing_set(FIG5_LITERAL, chk)
    assert out["data"]["found"] is False and "t = 0" in out["data"]["reason"]
    assert out["data"]["check_calls"] == 0   # the report's own check is reused


def test_time_budget_stops_before_a_round():
    res = cno_analysis.repair(h_only_set(), free="c_r", time_budget_s=0.0)
    assert not res.found and "time budget" in res.reason and res.rounds == []


# ----------------------------------------------------------------------------- the NLP


def test_analytic_nlp_hits_the_closed_form_nearest_point_of_the_h_stability_rule():
    # min sum dz_f^2 s.t. dz_cr + dz_lr - dz_ca - dz_la >= ln(10 (1 + m)) (Fig. 5: c_r l_r =
    # 0.1 c_a l_a) has, by Lagrange, every |dz_f| = ln(10 (1 + m)) / 4; no other constraint is
    # active there (r* = 0.77 < s_d / 1.05 = 1.9, l_r < l_a)
    from cno_analysis import pair
    from cno_analysis.repair import nlp

    free = ["potential.c_a", "potential.l_a", "potential.c_r", "potential.l_r"]
    m = nlp.Margins()
    sol = nlp.solve_nlp(DEFAULT, free, {f: 1.0 for f in free}, m,
                        [nlp.Start({"__r": 0.5}, None, "Fig. 5")], with_formation=False)
    assert sol.feasible, sol.status
    step = math.log(10 * (1 + m.h_stability)) / 4
    # IPOPT stops at tol 1e-9 on the KKT residual: 1e-7 relative on the values
    assert sol.values["potential.c_r"] == pytest.approx(math.exp(step), rel=1e-7)
    assert sol.values["potential.l_r"] == pytest.approx(0.1 * math.exp(step), rel=1e-7)
    assert sol.values["potential.c_a"] == pytest.approx(math.exp(-step), rel=1e-7)
    assert sol.values["potential.l_a"] == pytest.approx(math.exp(-step), rel=1e-7)
    # the NLP's pair spacing (root of the model's u') against the closed form of pair.py
    new = DEFAULT.replace(potential={f.split(".")[1]: v for f, v in sol.values.items()})
    assert sol.pair_spacing == pytest.approx(pair.closed_form_spacing(new.potential), rel=1e-7)
