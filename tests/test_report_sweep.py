"""``cno-analysis report --sweep DIR``: a sweep's phase diagrams and counts in the report.

The sweep directory is written here without Dask (the rows are :func:`evaluate_point`'s, the
same function the workers run); the counts the section shows are checked against ``check`` run
on every point, and a bad DIR is refused with one line and exit 2 before any analysis.
"""

from __future__ import annotations

import base64
import json
import subprocess
import sys
from collections import Counter

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cno_analysis import params as params_mod
from cno_analysis import check as check_mod
from cno_analysis.check import run_check
from cno_analysis.report import assemble, sections_check, write
from cno_analysis.report.sweep_section import check_sweep_dir, sweep_data
from cno_analysis.sweep import generate_points, loads
from cno_analysis.sweep import store
from cno_analysis.sweep.points import point_params_dict
from cno_analysis.sweep.runner import _metadata
from cno_analysis.sweep.task import SWEEP_PROVIDERS, evaluate_point

SPEC = """
[sweep]
analyses = ["pair", "theorem1", "scalability.verdict"]
[axes]
"potential.c_r" = { log_range = [0.5, 20.0, 3] }
"potential.l_r" = { values = [0.05, 0.5, 2.0] }
"""


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    spec = loads(SPEC)
    out = tmp_path_factory.mktemp("sweep") / "out"
    out.mkdir()
    rows = [evaluate_point(p.index, p.key, point_params_dict(spec.base, p.values),
                           spec.analyses, 60.0) for p in generate_points(spec)]
    store.write_parquet(out / store.RESULTS, rows, _metadata(spec))
    (out / store.SUMMARY).write_text(json.dumps({"points": len(rows), "workers": 2,
                                                 "scheduler": "local", "wall_time_s": 1.5,
                                                 "points_per_s": 6.0}))
    return spec, out


@pytest.fixture
def cheap_report(monkeypatch):
    """check reduced to its pairwise analyses and the report to its verdict and check list."""
    monkeypatch.setattr(assemble, "run_check",
                        lambda p: run_check(p, providers=check_mod.PROVIDERS[:3]))
    monkeypatch.setattr(assemble, "SECTION_BUILDERS", [("verdict", sections_check.section_verdict),
                                                    ("checks", sections_check.section_checks)])


def test_counts_are_check_s_verdicts_of_every_point(sweep_dir):
    spec, out = sweep_dir
    providers = [p for p in check_mod.PROVIDERS + SWEEP_PROVIDERS if p[0] in spec.analyses]
    expected = Counter()
    h = Counter()
    for p in generate_points(spec):
        r = run_check(params_mod.from_dict(point_params_dict(spec.base, p.values)),
                      providers=providers)
        expected[r.verdict] += 1
        h[r.sections["scalability"]["h_stable"]] += 1
    d = sweep_data(out)
    assert d["points"] == 9
    assert d["verdicts"] == {v: expected.get(v, 0) for v in ("pass", "fail", "inconclusive")}
    assert d["h_stable"] == {"true": h[True], "false": h[False], "null": 0}
    assert d["axes"] == ["potential.c_r", "potential.l_r"]
    assert d["analyses"] == list(spec.analyses) and d["summary"]["workers"] == 2


def test_report_embeds_the_phase_diagrams_and_counts(sweep_dir, cheap_report, tmp_path):
    from cno_analysis import schemas
    from cno_analysis.sweep.figures import phase_figures

    _, out = sweep_dir
    rep = assemble.gather(params_mod.DEFAULT, sweep=out)
    assert [s.key for s in rep.sections] == ["verdict", "sweep", "checks"]   # checks last
    sec = rep.sections[1]
    assert sec.available, sec.reason
    expected = {f"sweep_{n[:-4]}" for n in phase_figures(out / store.RESULTS)}
    assert set(sec.figures) == expected and "sweep_h_stability_c_r_l_r" in expected
    write.write_report(rep, tmp_path / "r")
    d = json.loads((tmp_path / "r" / "report.json").read_text())
    # the cheap check lacks sections check's schema requires: validate the sweep section alone
    from jsonschema import validate

    sections = schemas.load("report")["properties"]["report"]["properties"]["sections"]
    validate(d["report"]["sections"]["sweep"], sections["additionalProperties"])
    validate(d["report"]["sections"]["sweep"], sections["properties"]["sweep"])
    assert d["report"]["sections"]["sweep"]["data"] == json.loads(json.dumps(sweep_data(out)))
    md = (tmp_path / "r" / "report.md").read_text()
    html = (tmp_path / "r" / "report.html").read_text()
    for name in expected:
        assert f"figures/{name}.png" in md
        png = (tmp_path / "r" / "figures" / f"{name}.png").read_bytes()
        assert base64.b64encode(png).decode() in html
    v = sec.data["verdicts"]
    assert f"{v['pass']} / {v['fail']} / {v['inconclusive']}" in html


def _report(tmp_path, sweep):
    return subprocess.run([sys.executable, "-m", "cno_analysis", "report", "--out",
                           str(tmp_path / "o"), "--sweep", str(sweep)],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("case", ["missing", "file", "empty", "not_a_sweep"])
def test_bad_sweep_dir_is_one_line_exit_2_before_any_work(tmp_path, case):
    target = tmp_path / "s"
    if case == "file":
        target.write_text("x")
    elif case == "empty":
        target.mkdir()
    elif case == "not_a_sweep":
        target.mkdir()
        pq.write_table(pa.table({"a": [1]}), target / store.RESULTS)
    r = _report(tmp_path, target)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert line.count("\n") == 0 and "--sweep" in line and str(target) in line
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()
    with pytest.raises(Exception) as exc:
        check_sweep_dir(target)
    assert str(exc.value) in line
