"""A real Dask deployment on loopback: ``dask scheduler`` and two ``dask worker`` processes,
a sweep through ``--scheduler tcp://127.0.0.1:PORT``, its rows compared with the embedded
LocalCluster's, and one worker killed mid-sweep (docs/interface.md s. 8, issue 14 item 4).
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pyarrow.parquet as pq
import pytest

from cno_analysis.cli import main
from cno_analysis.sweep import generate_points, loads
from cno_analysis.sweep import store as store_mod
from cno_analysis.sweep.points import point_params_dict
from cno_analysis.sweep.runner import run_sweep
from cno_analysis.sweep.task import evaluate_batch

pytestmark = pytest.mark.slow

SPEC = """
[sweep]
analyses = ["pair", "theorem1"]
[axes]
"potential.c_r" = { log_range = [0.5, 4.0, 3] }
"potential.l_r" = { values = [0.05, 0.3] }
"""

#: 12 points whose formation analysis takes 0.2-1.7 s each (a search from many starts, ten
#: robots): not a fast analysis, so each point is its own task and a worker with one thread
#: holds one at a time. When the first row is stored, the worker to be killed is computing a
#: point and most points are still queued, however fast the machine; cheap analyses
#: (pair, theorem1: about 1 ms a point on a warm worker) let the whole sweep end within the
#: killer's polling interval.
KILL_SPEC = """
[sweep]
analyses = ["pair", "formation"]
[axes]
"potential.c_r" = { log_range = [0.5, 4.0, 4] }
"potential.l_r" = { values = [0.05, 0.3, 2.0] }
"formation.n_robots" = { values = [10] }
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args):
    # own session, so a kill of the group takes the nanny and its worker together
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(20)


@pytest.fixture(scope="module")
def deployment():
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = _start(["scheduler", "--host", "127.0.0.1", "--port", str(port),
                        "--no-dashboard"])
    workers = []
    try:
        deadline = time.monotonic() + 60
        while True:   # the scheduler accepts connections
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or scheduler.poll() is not None:
                    raise RuntimeError("dask scheduler did not start")
                time.sleep(0.2)
        for _ in range(2):
            workers.append(_start(["worker", address, "--host", "127.0.0.1", "--nthreads",
                                   "1", "--nworkers", "1", "--no-dashboard"]))
        yield address, workers
    finally:
        for p in workers + [scheduler]:
            _stop(p)


def _rows(out):
    return pq.read_table(out / "results.parquet").to_pylist()


def _comparable(row):
    return {k: v for k, v in row.items() if not (k == "seconds" or k.startswith("seconds."))}


def _filled(row):
    """:func:`_comparable` with the columns a row lacks (None in results.parquet, whose schema
    is the union of the rows') left out, and NaN equal to NaN."""
    return {k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
            for k, v in _comparable(row).items() if v is not None}


def test_scheduler_run_equals_the_local_cluster_run(deployment, tmp_path, capsys):
    address, _ = deployment
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    remote = tmp_path / "remote"
    assert main(["sweep", str(spec), "--out", str(remote), "--scheduler", address,
                 "--workers", "2"]) == 0
    summary = json.loads((remote / "summary.json").read_text())
    assert summary["scheduler"] == address and summary["workers"] == 2
    local = tmp_path / "local"
    run_sweep(loads(SPEC), local, workers=2)
    assert json.loads((local / "summary.json").read_text())["scheduler"] == "local"
    # same code, same points: every column but the timings equal, bit for bit
    assert [_filled(r) for r in _rows(remote)] == [_filled(r) for r in _rows(local)]


def test_killing_a_worker_mid_sweep_loses_no_point(deployment, tmp_path):
    address, workers = deployment
    spec = loads(KILL_SPEC)
    out = tmp_path / "kill"
    points = generate_points(spec)
    killed = threading.Event()
    stored_at_kill = []

    def kill_when_started():
        journal = out / store_mod.JOURNAL
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                lines = journal.read_text().count("\n") if journal.exists() else 0
            except OSError:
                lines = 0
            if lines >= 1:   # the first row: each worker holds a point
                os.killpg(workers[0].pid, signal.SIGKILL)
                stored_at_kill.append(len(store_mod.read_rows(out)))
                killed.set()
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_when_started, daemon=True)
    killer.start()
    result = run_sweep(spec, out, scheduler=address, workers=2)
    killer.join(5)
    assert killed.is_set(), "the sweep ended before a worker could be killed"
    assert stored_at_kill[0] < len(points) // 2, (
        f"the kill came too late to test anything: {stored_at_kill[0]} rows stored")
    assert workers[0].wait(10) is not None
    rows = _rows(out)
    assert sorted(r["point_index"] for r in rows) == list(range(len(points)))
    assert sorted(r["point_key"] for r in rows) == sorted(p.key for p in points)
    assert result.summary["done"] == result.summary["points"] == len(points)
    # the killed worker's tasks were rerun on the other one, not given up: each row is the one
    # an undisturbed evaluation of its point gives (an inconclusive formation search included)
    assert not any(r["error"] for r in rows)
    undisturbed = evaluate_batch([(p.index, p.key, point_params_dict(spec.base, p.values))
                                  for p in points], spec.analyses, spec.timeout)
    by_index = {r["point_index"]: _filled(r) for r in rows}
    assert [by_index[r["point_index"]] for r in undisturbed] == [_filled(r) for r in undisturbed]
