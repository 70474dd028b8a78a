"""Running sweeps on an embedded Dask LocalCluster: rows equal ``check``, resume, the journal,
time-outs, the summary and the figures (docs/interface.md s. 8).

One LocalCluster of two single-thread worker processes serves the module; the sweeps use the
cheap analyses (pair, theorem1: tens of milliseconds a point) on a few points.
"""

from __future__ import annotations

import json
import math
import time

import pyarrow.parquet as pq
import pytest

from cno_analysis import params as params_mod
from cno_analysis.check import PROVIDERS, run_check
from cno_analysis.cli import main
from cno_analysis.sweep import generate_points, loads
from cno_analysis.sweep import store as store_mod
from cno_analysis.sweep.points import point_params_dict
from cno_analysis.sweep.runner import run_sweep

SPEC = """
[sweep]
analyses = ["pair", "theorem1"]
[axes]
"potential.c_r" = { log_range = [0.5, 4.0, 3] }
"potential.l_r" = { values = [0.05, 0.3] }
"""

def comparable(row: dict) -> dict:
    return {k: v for k, v in row.items() if not (k == "seconds" or k.startswith("seconds."))}


@pytest.fixture(scope="module")
def client():
    import logging

    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0",
                           silence_logs=logging.ERROR)
    c = Client(cluster)
    yield c
    try:   # a worker ended by the time-out test may still be restarting: not a test result
        c.close()
        cluster.close()
    except Exception as exc:  # noqa: BLE001
        import warnings

        warnings.warn(f"LocalCluster teardown: {type(exc).__name__}: {exc}")


@pytest.fixture(scope="module")
def first_run(client, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "out"
    spec = loads(SPEC)
    result = run_sweep(spec, out, client=client)
    return spec, out, result


def test_every_point_has_one_row_equal_to_check(first_run):
    spec, out, result = first_run
    rows = pq.read_table(out / "results.parquet").to_pylist()
    points = generate_points(spec)
    assert [r["point_index"] for r in rows] == list(range(len(points)))
    assert [r["point_key"] for r in rows] == [p.key for p in points]
    providers = [p for p in PROVIDERS if p[0] in spec.analyses]
    for p in points[::2]:   # three of the six points, recomputed here by check itself
        params = params_mod.from_dict(point_params_dict(spec.base, p.values))
        direct = run_check(params, providers=providers)
        row = rows[p.index]
        assert row["verdict"] == direct.verdict
        assert {k[len("status."):]: v for k, v in row.items()
                if k.startswith("status.") and v is not None} == \
            {c.name: c.status for c in direct.checks}
        spacing = direct.sections["pair"]["spacing"]
        assert row["pair.spacing"] == spacing   # the same code: bit for bit
        assert row["potential.c_r"] == p.values["potential.c_r"]
        assert row["potential.c_a"] == spec.base.potential.c_a   # every parameter is a column
        # analyses not run are null
        assert row["scalability.h_stable"] is None and row["tracking.d"] is None
        assert row["seconds"] >= row["seconds.pair"] > 0
    assert result.complete


def test_summary_has_the_contract_keys(first_run):
    spec, out, result = first_run
    summary = json.loads((out / "summary.json").read_text())
    assert summary["schema"] == "cno-analysis/sweep/1"
    assert summary["points"] == summary["done"] == 6
    assert sum(summary["verdicts"].values()) == 6
    rows = pq.read_table(out / "results.parquet").to_pylist()
    for v, n in summary["verdicts"].items():
        assert n == sum(r["verdict"] == v for r in rows)
    assert summary["wall_time_s"] > 0 and summary["points_per_s"] > 0
    assert summary["scheduler"] == "local" and summary["workers"] == 2
    assert not (out / store_mod.JOURNAL).exists()   # emptied once the Parquet file is whole


def test_resume_runs_only_the_missing_points_and_never_duplicates(first_run, client, tmp_path):
    spec, out, _ = first_run
    rows = pq.read_table(out / "results.parquet").to_pylist()
    work = tmp_path / "resume"
    work.mkdir()
    meta = store_mod.read_metadata(out / "results.parquet")
    store_mod.write_parquet(work / "results.parquet", rows[:2], meta)   # a partial sweep
    # ... and one row only in the journal, as a kill between two Parquet writes leaves it
    with open(work / store_mod.JOURNAL, "w") as fh:
        fh.write(json.dumps(rows[4]) + "\n" + '{"point_key": "torn')
    result = run_sweep(spec, work, client=client, resume=True)
    assert result.summary["resumed"] == 3 and result.summary["computed"] == 3
    again = pq.read_table(work / "results.parquet").to_pylist()
    assert [comparable(r) for r in again] == [comparable(r) for r in rows]
    assert [r["seconds"] for r in again[:2]] == [r["seconds"] for r in rows[:2]]  # kept as is
    # a second resume has nothing to do
    result = run_sweep(spec, work, client=client, resume=True)
    assert result.summary["computed"] == 0 and result.summary["done"] == 6


def test_resume_moves_rows_of_other_points_aside(first_run, client, tmp_path):
    spec, out, _ = first_run
    work = tmp_path / "changed"
    work.mkdir()
    (work / "results.parquet").write_bytes((out / "results.parquet").read_bytes())
    changed = loads(SPEC.replace("0.05, 0.3", "0.05, 0.2"))   # three points change
    result = run_sweep(changed, work, client=client, resume=True)
    assert result.summary["resumed"] == 3 and result.summary["stale"] == 3
    assert len(pq.read_table(work / "results.stale.parquet")) == 3
    assert {r["potential.l_r"] for r in pq.read_table(work / "results.parquet").to_pylist()} \
        == {0.05, 0.2}


def test_an_analysis_that_raises_or_times_out_is_an_inconclusive_row(monkeypatch):
    from cno_analysis import check
    from cno_analysis.sweep.task import evaluate_point

    def slow(params):
        time.sleep(5.0)

    def broken(params):
        raise ZeroDivisionError("boom")

    entries = {e[0]: e for e in check.PROVIDERS}
    monkeypatch.setattr(check, "PROVIDERS", [("pair", slow, ("pair",)),
                                             ("theorem1", broken, ("theorem1",)),
                                             entries["audit"]])
    t0 = time.perf_counter()
    row = evaluate_point(0, "k", params_mod.to_dict(params_mod.DEFAULT),
                         ("audit", "pair", "theorem1"), timeout=0.3)
    assert time.perf_counter() - t0 < 3.0
    assert row["verdict"] == "inconclusive"
    assert row["status.pair"] == "inconclusive" and row["timed_out"] == "pair"
    assert row["status.theorem1"] == "inconclusive"
    assert "timed out after 0.3 s" in row["error"] and "ZeroDivisionError: boom" in row["error"]
    assert row["status.audit.eq6_vs_eq7"] == "pass"   # the other analyses still ran
    assert row["pair.spacing"] is None


def test_figures_are_regenerated_from_the_parquet_file_alone(first_run, tmp_path):
    from cno_analysis.sweep.figures import main as figures_main

    _, out, result = first_run
    assert {f.rsplit("/", 1)[-1] for f in result.figures} == {
        "verdict_c_r_l_r.png", "spacing_c_r_l_r.png"}
    alone = tmp_path / "alone"
    alone.mkdir()
    (alone / "results.parquet").write_bytes((out / "results.parquet").read_bytes())
    assert figures_main([str(alone)]) == 0
    made = sorted(p.name for p in (alone / "figures").iterdir())
    assert made == ["spacing_c_r_l_r.png", "verdict_c_r_l_r.png"]
    for name in made:
        data = (alone / "figures" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) < 100_000


def test_cli_runs_a_sweep_and_refuses_to_overwrite_without_resume(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('[sweep]\nanalyses = ["theorem1"]\n[axes]\n'
                    '"potential.c_r" = { values = [0.5, 2.0] }\n')
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    assert "2/2 points stored" in capsys.readouterr().out
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume" in err[0]
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 0
    assert "0 computed, 2 resumed" in capsys.readouterr().out


def test_progress_line_shows_rate_and_eta_on_a_terminal_only():
    import io

    from cno_analysis.progress import TerminalLines, Update
    from cno_analysis.sweep.runner import ProgressLine

    class Tty(io.StringIO):
        def isatty(self):
            return True

    line = ProgressLine(10, None)   # no progress callable: nothing at all, no error
    line.update(5, force=True)
    line.close()
    tty = Tty()
    sent = []
    show = TerminalLines(tty)
    line = ProgressLine(10, lambda m: (sent.append(m), show(m)))
    line.start -= 2.0   # as if two seconds had passed: 5 points in 2 s
    line.update(5, force=True)
    text = tty.getvalue()
    assert "5/10 points" in text and "points/s" in text and "ETA" in text
    rate = float(text.split("points, ")[1].split(" points/s")[0])
    assert 2.0 <= rate <= 2.5   # 5 / (2 s + the time since start), start moved by 2 s
    line.close()   # the last update again, final: the terminal line ends
    assert [type(m) for m in sent] == [Update, Update] and sent[1].final and sent[0] == sent[1]
    assert tty.getvalue().endswith("\n") and tty.getvalue().count("\n") == 1
    eta = float(text.split("ETA ")[1].split(" s")[0])
    assert eta == pytest.approx(5 / rate, abs=1.0)


def test_scalability_verdict_has_check_s_status_and_numbers():
    from cno_analysis.sweep.task import evaluate_point

    providers = [p for p in PROVIDERS if p[0] == "scalability"]
    # one point on each branch of the rule, where check's spacing curve is quick (about 1 s;
    # elsewhere it takes up to minutes, which is why the sweep analysis exists). The H-stable
    # side is covered against the closed-form rule in test_sweep_hstability.py.
    for c_r, l_r in [(0.5, 0.05), (0.5, 2.0)]:
        d = params_mod.to_dict(params_mod.DEFAULT)
        d["potential"].update(c_r=c_r, l_r=l_r)
        d["formation"]["n_robots"] = 5
        row = evaluate_point(0, "k", d, ("scalability.verdict",), 60.0)
        direct = run_check(params_mod.from_dict(d), providers=providers)
        want = {c.name: c.status for c in direct.checks}["scalability.h_stability"]
        assert row["status.scalability.h_stability"] == want
        assert row["scalability.h_stable"] == direct.sections["scalability"]["h_stable"]
        assert row["scalability.with_cutoff"] == direct.sections["scalability"]["with_cutoff"]


def test_a_timed_out_point_ends_its_worker_and_the_sweep_goes_on(client, tmp_path):
    # check's scalability section takes 2.4 s at this point here (its spacing curve to
    # N = 200, stopped by a count of work, so not faster on a faster machine by much), so a
    # 0.3 s limit times it out; pair still gives its numbers
    spec = loads('[sweep]\nanalyses = ["pair", "scalability"]\ntimeout = 0.3\n[axes]\n'
                 '"potential.c_r" = { values = [2.0] }\n"potential.l_r" = { values = [0.3] }\n'
                 '"formation.n_robots" = { values = [200] }\n')
    before = set(client.scheduler_info()["workers"])
    result = run_sweep(spec, tmp_path / "t", client=client, figures=False)
    (row,) = pq.read_table(tmp_path / "t" / "results.parquet").to_pylist()
    assert row["timed_out"] == "scalability" and row["status.scalability"] == "inconclusive"
    assert row["verdict"] == "inconclusive" and row["pair.spacing"] is not None
    assert result.complete
    # the worker that ran it was ended (its thread cannot be stopped) and its nanny replaced it
    client.wait_for_workers(2, timeout=120)
    deadline = time.monotonic() + 120
    while set(client.scheduler_info()["workers"]) == before and time.monotonic() < deadline:
        time.sleep(0.2)
    assert set(client.scheduler_info()["workers"]) != before
    client.wait_for_workers(2, timeout=120)


def test_tracking_analytic_is_check_s_tracking_section_without_the_simulation():
    from cno_analysis.status import combine
    from cno_analysis.sweep.task import evaluate_point

    d = params_mod.to_dict(params_mod.DEFAULT)
    d["potential"]["c_r"] = 3.0
    row = evaluate_point(0, "k", d, ("tracking.analytic",), 120.0)
    direct = run_check(params_mod.from_dict(d),
                       providers=[p for p in PROVIDERS if p[0] == "tracking"])
    want = {c.name: c.status for c in direct.checks if c.name != "tracking.simulation"}
    got = {k[len("status."):]: v for k, v in row.items()
           if k.startswith("status.") and v is not None}
    assert got == want and "tracking.simulation" in {c.name for c in direct.checks}
    assert row["verdict"] == combine(want.values())
    assert row["tracking.d"] == direct.sections["tracking"]["d"]          # bit for bit
    assert row["tracking.delta"] == direct.sections["tracking"]["delta"]


def test_worker_allocator_tuning_is_accepted_on_glibc():
    import platform
    import sys as _sys

    from cno_analysis.sweep.task import _tune_allocator

    if not _sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt tuning applies to glibc only")
    assert _tune_allocator() is True     # both thresholds accepted by glibc's mallopt


def test_journal_keeps_non_finite_numbers_and_reads_the_earlier_spelling(tmp_path):
    """A row's +-inf / nan survive the journal (what a kill before the next Parquet write
    leaves), and journals written by earlier versions ({"float": "inf"}) still read."""
    rows = [{"point_index": 0, "point_key": "a", "verdict": "fail", "pair.spacing": math.inf,
             "tracking.d": -math.inf, "formation.min_spacing": math.nan, "error": None},
            {"point_index": 1, "point_key": "b", "verdict": "pass", "pair.spacing": 1.5}]
    store = store_mod.RowStore(tmp_path, {"schema": "x"})
    assert store.add(rows) == 2 and store.add(rows[:1]) == 0   # one row per key
    store._journal.close()   # as a kill leaves it: the journal only, no Parquet file
    with open(tmp_path / store_mod.JOURNAL, "a") as fh:
        fh.write('{"point_index": 2, "point_key": "c", "pair.spacing": {"float": "-inf"}}\n')
    got = {r["point_key"]: r for r in store_mod.read_rows(tmp_path)}
    assert got["a"]["pair.spacing"] == math.inf and got["a"]["tracking.d"] == -math.inf
    assert math.isnan(got["a"]["formation.min_spacing"]) and got["a"]["error"] is None
    assert got["b"] == rows[1] and got["c"]["pair.spacing"] == -math.inf
    # and the Parquet file written from them holds the same values
    store_mod.write_parquet(tmp_path / store_mod.RESULTS, list(got.values()), {})
    back = {r["point_key"]: r for r in store_mod.read_rows_file(tmp_path / store_mod.RESULTS)}
    assert back["a"]["pair.spacing"] == math.inf and back["c"]["verdict"] is None


def test_the_code_version_covers_the_simulators_c_driver(monkeypatch):
    """A sweep's rows are reused by --resume only under the same code_version: it must change
    when the C the compiled simulator is built from changes, not only the Python."""
    from pathlib import Path

    from cno_analysis.sweep import points

    compute = points.code_version.__wrapped__   # the uncached function
    base = compute()
    real = Path.read_bytes

    def edited(self):
        data = real(self)
        return data + b"/* edited */" if self.name == "driver.c" else data

    monkeypatch.setattr(Path, "read_bytes", edited)
    assert compute() != base
