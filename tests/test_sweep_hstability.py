"""The committed H-stability sweep (examples/sweep_hstability.toml -> reports/sweep_hstability/)
against the analytic rule, at every sampled point (issue 14 item 6).

The rule is recomputed here from each row's parameters, independently of the toolkit
(proofs/scalability.md): without a cut-off, u = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a} is H-stable
iff c_r l_r >= c_a l_a when l_r < l_a, and c_r >= c_a when l_r > l_a. With the cut-off at s_d,
the cases this test can decide by itself: u(0) = c_r - c_a < 0 collapses whatever the cut-off
(N robots on one point); u >= 0 on [0, s_d) keeps the truncated potential >= 0, H-stable.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from cno_analysis.sweep import generate_points, load
from cno_analysis.sweep.store import read_metadata

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "sweep_hstability.toml"
REPORT = ROOT / "reports" / "sweep_hstability"


def analytic_h_stable(c_r, l_r, c_a, l_a) -> bool:
    return c_r * l_r >= c_a * l_a if l_r < l_a else c_r >= c_a


@pytest.fixture(scope="module")
def rows():
    return pq.read_table(REPORT / "results.parquet").to_pylist()


def test_the_report_is_the_committed_example(rows):
    meta = read_metadata(REPORT / "results.parquet")
    assert meta["spec"] == EXAMPLE.read_text(encoding="utf-8")
    spec = load(EXAMPLE)
    points = generate_points(spec)
    assert sorted(r["point_index"] for r in rows) == list(range(len(points)))
    for r in rows:
        p = points[r["point_index"]]
        assert {f: r[f] for f in p.values} == p.values


def test_sampled_h_stability_matches_the_analytic_rule_at_every_point(rows):
    decided = [r for r in rows if r["scalability.h_stable"] is not None]
    # a point without a value timed out (sweep.timeout) and says so; they must be few
    for r in rows:
        if r["scalability.h_stable"] is None:
            assert "scalability" in (r["timed_out"] or "") or r["error"]
    assert len(decided) >= 0.8 * len(rows)
    seen = set()
    for r in decided:
        want = analytic_h_stable(r["potential.c_r"], r["potential.l_r"], r["potential.c_a"],
                                 r["potential.l_a"])
        assert r["scalability.h_stable"] == want, r
        seen.add((r["potential.l_r"] < r["potential.l_a"], want))
    # both branches of the rule, each on both sides of its boundary, were sampled
    assert seen == {(True, True), (True, False), (False, True), (False, False)}


def test_with_cutoff_agrees_where_the_rule_decides_it(rows):
    checked = 0
    for r in rows:
        cut = r["scalability.with_cutoff"]
        if cut is None:
            continue
        c_r, l_r, c_a, l_a = (r[f"potential.{k}"] for k in ("c_r", "l_r", "c_a", "l_a"))
        s_d = r["potential.sensing_distance"]
        rad = np.linspace(0.0, s_d, 20001)[:-1]
        u = c_r * np.exp(-rad ** 2 / l_r) - c_a * np.exp(-rad ** 2 / l_a)
        if c_r - c_a < 0:
            assert cut == "catastrophic", r
            checked += 1
        elif u.min() >= 0:
            assert cut == "scalable", r
            checked += 1
    assert checked >= len(rows) // 2


def test_the_controllers_cutoff_verdict_agrees_where_the_rule_decides_it(rows):
    """The column that decides check's verdict: w = (u - u(s_d)) 1{r < s_d}; w(0) < 0 collapses
    (N robots on one point), w >= 0 below s_d is H-stable (energy >= 0)."""
    checked = 0
    for r in rows:
        cut = r.get("scalability.controller")
        if cut is None:
            continue
        c_r, l_r, c_a, l_a = (r[f"potential.{k}"] for k in ("c_r", "l_r", "c_a", "l_a"))
        s_d = r["potential.sensing_distance"]
        rad = np.linspace(0.0, s_d, 20001)
        u = c_r * np.exp(-rad ** 2 / l_r) - c_a * np.exp(-rad ** 2 / l_a)
        w = u[:-1] - u[-1]
        inner = rad[:-1] < 0.99 * s_d   # w -> 0 at s_d: there u must decrease instead
        if w[0] < -1e-9:
            assert cut == "catastrophic", r
            checked += 1
        elif w[inner].min() >= 1e-9 and np.all(np.diff(u[len(w[inner]):]) < 0):
            assert cut == "scalable", r
            checked += 1
        want = {"scalable": "pass", "catastrophic": "fail"}.get(cut, "inconclusive")
        assert r["status.scalability.h_stability"] == want, r
    assert checked >= len(rows) // 3


def test_the_figures_are_there_and_small():
    figures = sorted((REPORT / "figures").glob("*.png"))
    names = {f.name for f in figures}
    assert {"verdict_c_r_l_r.png", "h_stability_c_r_l_r.png", "spacing_c_r_l_r.png"} <= names
    assert all(f.stat().st_size < 150_000 for f in figures)


def test_example_specs_are_valid():
    for path in sorted((ROOT / "examples").glob("sweep_*.toml")):
        assert load(path).n_points > 0
