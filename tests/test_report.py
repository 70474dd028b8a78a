"""``cno-analysis report``: the files exist, the HTML is self-contained, every number it shows
comes from the check object, and the committed reports under ``reports/`` are reproduced."""

from __future__ import annotations

import base64
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cno_analysis import params as params_mod
from cno_analysis.check import run_check
from cno_analysis.jsonio import json_safe
from cno_analysis.report import (assemble, context, regenerate, sections_check, sections_tracking,
                                 write)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A quick report: the paper's Fig. 5 set, 6 robots for 1 s, no paper scenarios."""
    p = params_mod.DEFAULT.replace(formation={"n_robots": 6}, scenario={"duration": 1.0})
    out = tmp_path_factory.mktemp("rep") / "report"
    rep = write.build_report(p, out, paper_scenarios=False)
    return p, out, rep


def test_report_json_follows_the_shipped_schema(small):
    from cno_analysis import schemas

    _, out, _ = small
    schemas.validate(json.loads((out / "report.json").read_text()), "report")


def test_files_exist(small):
    _, out, rep = small
    assert sorted(x.name for x in out.iterdir()) == ["figures", "report.html", "report.json",
                                                     "report.md"]
    pngs = sorted(x.stem for x in (out / "figures").glob("*.png"))
    assert pngs == sorted(rep.figures)
    for name in ("potential_force", "theorem1_region", "formation_equilibrium", "spacing_vs_n",
                 "tracking_bounds", "lyapunov_levels", "scenario_trajectories"):
        assert name in pngs
    for png in (out / "figures").glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_html_is_self_contained(small):
    _, out, rep = small
    html = (out / "report.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//|file:)""", html)
    assert "<script" not in html and "<link" not in html
    srcs = re.findall(r'<img[^>]*src="([^"]+)"', html)
    assert len(srcs) == len(rep.figures)
    embedded = {base64.b64decode(s.split(",", 1)[1]) for s in srcs}
    for png in (out / "figures").glob("*.png"):
        assert png.read_bytes() in embedded
    assert rep.check.verdict.upper() in html


def test_json_is_the_check_object_plus_the_report(small):
    p, out, rep = small
    d = json.loads((out / "report.json").read_text())
    again = json.loads(json.dumps(rep.check.to_dict()))
    assert d["schema"] == "cno-analysis/check/1"
    assert d["verdict"] == again["verdict"]
    assert [c["name"] for c in d["checks"]] == [c["name"] for c in again["checks"]]
    for key in ("audit", "pair", "theorem1"):
        assert d[key] == again[key]
    assert d["report"]["schema"] == assemble.REPORT_SCHEMA
    secs = d["report"]["sections"]
    assert secs["verdict"]["data"]["verdict"] == d["verdict"]
    assert secs["pair"]["data"]["spacing"] == d["pair"]["spacing"]
    assert secs["paper_scenarios"]["available"] is False


def test_markdown_shows_the_verdict_and_links_every_figure(small):
    _, out, rep = small
    md = (out / "report.md").read_text()
    assert f"**Verdict: {rep.check.verdict.upper()}**" in md
    for name in rep.figures:
        assert f"(figures/{name}.png)" in md


def test_verdict_section_lists_failing_checks(small):
    _, _, rep = small
    failing = [c.name for c in rep.check.checks if c.status != "pass"]
    verdict = rep.sections[0]
    assert verdict.key == "verdict"
    assert [row[0] for row in verdict.table] == failing


@pytest.fixture
def cheap_check(monkeypatch):
    """``check`` reduced to its pairwise analyses, for tests of the report machinery."""
    from cno_analysis import check

    monkeypatch.setattr(assemble, "run_check",
                        lambda p: run_check(p, providers=check.PROVIDERS[:3]))


def test_missing_analysis_says_not_available(tmp_path, monkeypatch, cheap_check):
    def broken(ctx):
        raise RuntimeError("no such analysis")
    monkeypatch.setattr(assemble, "SECTION_BUILDERS",
                        [("verdict", sections_check.section_verdict), ("pair", broken)])
    rep = assemble.gather(params_mod.DEFAULT)
    pair = rep.sections[1]
    assert not pair.available and "no such analysis" in pair.reason
    assert "not available" in rep.sections[0].text[-1]
    write.write_report(rep, tmp_path / "r")
    assert "not available: the analysis raised RuntimeError" in (tmp_path / "r" / "report.html").read_text()


def test_write_is_atomic_and_replaces_the_directory(tmp_path, monkeypatch, cheap_check):
    monkeypatch.setattr(assemble, "SECTION_BUILDERS", [("verdict", sections_check.section_verdict)])
    rep = assemble.gather(params_mod.DEFAULT)
    out = tmp_path / "r"
    write.write_report(rep, out)             # an earlier report ...
    (out / "stale.txt").write_text("old")    # ... with a leftover in it
    write.write_report(rep, out)
    assert not (out / "stale.txt").exists()
    assert [x.name for x in tmp_path.iterdir()] == ["r"]  # no temporary left behind
    bad = tmp_path / "file"
    bad.write_text("x")
    from cno_analysis.errors import InputError
    with pytest.raises(InputError):
        write.write_report(rep, bad)


def test_cli_report_bad_input_is_one_line_exit_2(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[potential]\nl_r = -0.1\n")
    r = subprocess.run([sys.executable, "-m", "cno_analysis", "report", str(f), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "potential.l_r" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- committed reports


def _numbers(obj, prefix=""):
    """Flatten every number of a JSON value into {path: value}."""
    out = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(_numbers(v, f"{prefix}.{k}"))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.update(_numbers(v, f"{prefix}[{i}]"))
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        out[prefix] = float(obj)
    return out


_REGEN = ("if the analyses changed on purpose, regenerate the committed reports: "
          "python -m cno_analysis.report.regenerate")


def _close(a: dict, b: dict, rtol: float):
    assert a.keys() == b.keys(), f"{sorted(set(a) ^ set(b))[:10]}; {_REGEN}"
    bad = {k: (a[k], b[k]) for k in a
           if not math.isclose(a[k], b[k], rel_tol=rtol, abs_tol=1e-9)}
    assert not bad, f"{bad}; {_REGEN}"


@pytest.mark.parametrize("name", sorted(regenerate.REPORTS))
def test_committed_report_cheap_sections_reproduce(name):
    """audit, pair and theorem1 are recomputed for every committed report (fast); the numbers
    must match the committed report.json (rtol 1e-9: the same code on the same inputs)."""
    path = ROOT / "reports" / name / "report.json"
    assert path.exists(), f"reports/{name}/ is missing: run python -m cno_analysis.report.regenerate"
    committed = json.loads(path.read_text())
    p = params_mod.load(ROOT / regenerate.REPORTS[name])
    assert committed["report"]["parameters"] == json_safe(params_mod.to_dict(p))
    from cno_analysis.check import audit_section, pair_section
    fresh = {"audit": audit_section.section(p).data, "pair": pair_section.pair_section(p).data,
             "theorem1": pair_section.theorem1_section(p).data}
    for key, data in fresh.items():
        _close(_numbers(json.loads(json.dumps(json_safe(data)))),
               _numbers(committed[key]), 1e-9)


def test_committed_h_stable_report_regenerates():
    """One committed report recomputed: its check object and its scenario's simulation summary
    agree with the committed report.json (wall times and solver timings aside)."""
    from cno_analysis.simulate import simulate

    name = "h_stable"
    committed = json.loads((ROOT / "reports" / name / "report.json").read_text())
    p = params_mod.load(ROOT / regenerate.REPORTS[name])
    fresh = json.loads(json.dumps(run_check(p).to_dict()))
    assert fresh["verdict"] == committed["verdict"]
    assert [c["status"] for c in fresh["checks"]] == [c["status"] for c in committed["checks"]]
    # Solver internals (starts, iterations, residuals below tolerance, timings) and the
    # positions (defined only up to the rotation about P_r) may change with the solver; the
    # physics must not: energies, spacings, spectra, classifications.
    skip = ("wall_time", "timings", "search_total", "starts", "iterations", "positions",
            "residual", "tolerance", "distinct_minima")
    for key in ("pair", "formation", "scalability"):
        a = {k: v for k, v in _numbers(fresh[key]).items() if not any(s in k for s in skip)}
        b = {k: v for k, v in _numbers(committed[key]).items() if not any(s in k for s in skip)}
        _close(a, b, 1e-6)
    from cno_analysis.scenario import step_stability

    run = simulate(p)
    step_stability.attach(run)  # as the report does
    a = _numbers(run.summary)
    b = _numbers(committed["report"]["sections"]["scenario"]["data"]["summary"])
    # wall times, and their split (summary keys added after these reports were committed)
    for d in (a, b):
        for k in [k for k in d if k.endswith("_time_s")]:
            d.pop(k)
    _close(a, b, 1e-9)


def test_reports_index_is_up_to_date():
    assert (ROOT / "reports" / "README.md").read_text() == regenerate.render_index()


@pytest.mark.parametrize("tracking", [{"v_max": 2.0}, {"w_max": 3.0}, {"sample_period": 0.05}])
def test_a_loop_without_a_certificate_gets_no_proved_bound_drawn(tracking):
    # saturation or sampling: the unsaturated law's certificate is no bound of this loop, so
    # no Lyapunov level set is drawn as proved, and W/gamma (no pass-through) is never "pass"
    from types import SimpleNamespace

    from cno_analysis.check import PROVIDERS

    p = params_mod.DEFAULT.replace(tracking=tracking)
    result = run_check(p, providers=[e for e in PROVIDERS if e[0] == "tracking"])
    ctx = context.Context(p, result, None)
    t = np.linspace(0.0, 1.0, 11)
    state = np.stack([np.column_stack([t, 0 * t, 0 * t])] * 3, axis=1)   # (steps, robots, 3)
    ctx.cache["scenario_run"] = SimpleNamespace(state=state, desired=state[:, :, :2] + 0.1)
    assert sections_tracking.lyapunov_figure(ctx) is None
    methods = sections_tracking.section_tracking(ctx).data["methods"]
    assert all(m["status"] != "pass" for m in methods)
    # the positive control: the same context with the default loop draws the level sets
    ctx_default = context.Context(params_mod.DEFAULT, run_check(
        params_mod.DEFAULT, providers=[e for e in PROVIDERS if e[0] == "tracking"]), None)
    ctx_default.cache["scenario_run"] = ctx.cache["scenario_run"]
    assert sections_tracking.lyapunov_figure(ctx_default) == "lyapunov_levels"
    default_methods = sections_tracking.section_tracking(ctx_default).data["methods"]
    assert [m["status"] == "pass" for m in default_methods] == [True, False, False]
    assert default_methods[0]["d"] == ctx_default.checks["tracking"]["d"]
