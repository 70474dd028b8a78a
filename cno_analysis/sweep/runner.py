"""Running a sweep on Dask: an embedded ``LocalCluster`` by default, or a scheduler address.

The driver submits one task per batch of points (:func:`.task.evaluate_packed`, imported by
the workers by name; the batch's parameter dicts travel as one packed value), stores each batch as it finishes (:class:`.store.RowStore`), and writes
``summary.json`` and the figures at the end. Dask reruns the tasks of a worker that dies; the
store keeps one row per point key whatever Dask does, and a batch that Dask gives up on (its
workers died too often, ``KilledWorker``) becomes ``inconclusive`` rows naming the reason, so
every point ends with exactly one row.
"""

from __future__ import annotations

import logging
from concurrent.futures import CancelledError
import os
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..fileio import write_atomic
from ..jsonio import dumps
from ..progress import Progress, Update, checked
from ..status import FAIL, INCONCLUSIVE, PASS
from . import store as store_mod
from .points import Point, code_version, generate_points, point_params_dict
from .spec import SweepSpec
from .task import evaluate_batch, evaluate_packed, evaluate_point, pack_batch

__all__ = ["SCHEMA", "SweepResult", "run_sweep", "batch_size", "ProgressLine"]

SCHEMA = "cno-analysis/sweep/1"
#: Largest number of points per task: with the cheap analyses (~3 ms a point) a task takes
#: ~0.4 s, so a killed worker loses little work, while the scheduler's and the driver's cost
#: per task (a few ms of the driver's CPU, which shares the cores) is spread over many points.
MAX_BATCH = 128
#: Times a task that Dask gave up on (KilledWorker) is submitted afresh before its points are
#: stored as inconclusive rows.
RESUBMIT_KILLED = 3
#: Seconds to wait for ``--workers N`` workers to join a scheduler given by address.
WAIT_FOR_WORKERS_S = 60.0


@dataclass
class SweepResult:
    """What a sweep did: the summary written to summary.json and where the files are."""

    summary: dict
    out_dir: Path
    figures: list[str]

    @property
    def complete(self) -> bool:
        return self.summary["done"] == self.summary["points"]


#: Analyses that take milliseconds a point (tracking.analytic: tens, and seconds for the
#: interval proof of each new k / gamma); any other takes seconds, and then each point is
#: its own task (rows arrive one by one, a killed worker loses one point's work).
FAST_ANALYSES = frozenset({"audit", "pair", "theorem1", "scalability.verdict",
                           "tracking.analytic"})


#: Axes that give tracking.analytic a new unit problem (k / gamma) a point, each proved anew.
_NEW_PROOF_AXES = frozenset({"tracking.k", "tracking.gamma"})


def batch_size(n_todo: int, n_workers: int, analyses=(), fields=()) -> int:
    """Points per task: 1 when an analysis takes seconds (``tracking.analytic`` too when
    ``fields``, the swept ones, change k / gamma); else about four tasks per worker or more,
    at most :data:`MAX_BATCH` points each (the scheduler's cost per task is ~1 ms)."""
    if not set(analyses) <= FAST_ANALYSES:
        return 1
    if "tracking.analytic" in analyses and _NEW_PROOF_AXES & set(fields):
        return 1
    return max(1, min(MAX_BATCH, n_todo // max(1, 4 * n_workers)))


class ProgressLine:
    """The sweep's counter (points done, rate, ETA), sent to a ``progress`` callable as
    :class:`cno_analysis.progress.Update` messages at most every 0.2 s; ``None`` is silence."""

    def __init__(self, total: int, progress: Progress | None = None):
        self.progress = progress
        self.enabled = progress is not None
        self.total = total
        self.start = time.monotonic()
        self._last = 0.0
        self._text: str | None = None   # last update sent

    def update(self, done: int, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        elapsed = max(now - self.start, 1e-9)
        rate = done / elapsed
        eta = (self.total - done) / rate if rate > 0 else float("inf")
        eta_txt = f"{eta:.0f} s" if eta != float("inf") else "?"
        self._text = f"sweep: {done}/{self.total} points, {rate:.1f} points/s, ETA {eta_txt}   "
        self.progress(Update(self._text))

    def close(self) -> None:
        """Send the last update again as the final one (the terminal ends the line)."""
        if self.enabled and self._text is not None:
            text, self._text = self._text, None
            self.progress(Update(text, final=True))


def _metadata(spec: SweepSpec) -> dict:
    from .. import params as params_mod

    return {"schema": SCHEMA, "axes": list(spec.fields), "log_axes": list(spec.log_fields),
            "design": "grid" if spec.sampling is None else spec.sampling.method,
            "analyses": list(spec.analyses), "base": params_mod.to_dict(spec.base),
            "base_path": spec.base_path, "code_version": code_version(),
            "spec": spec.source_text}


def _check_workers(client, need: int | None) -> int:
    """Wait for ``need`` workers (default: at least one) and refuse workers running other
    code: their rows would be keyed by a code version they do not have."""
    want = need or 1
    try:
        client.wait_for_workers(want, timeout=WAIT_FOR_WORKERS_S)
    except Exception:  # noqa: BLE001 - distributed raises TimeoutError or its own
        have = len(client.scheduler_info().get("workers", {}))
        raise InputError(f"--scheduler: {have} worker(s) connected, waited "
                         f"{WAIT_FOR_WORKERS_S:g} s for {want}") from None
    mine = code_version()
    versions = client.run(code_version)
    for address, theirs in versions.items():
        if theirs != mine:
            raise InputError(f"--scheduler: worker {address} runs cno-analysis {theirs}, this "
                             f"driver runs {mine}; install the same code on every worker")
    return len(versions)


def _start(scheduler: str | None, workers: int | None):
    """(client, cluster or None, scheduler label)."""
    from dask.distributed import Client, LocalCluster

    if scheduler is None:
        import dask

        n = workers or os.cpu_count() or 1
        dask.config.set({"distributed.scheduler.allowed-failures": 10})
        # loopback only; the dashboard on a free port (8787 may be taken by another cluster)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0",
                               silence_logs=logging.CRITICAL)   # our own lines say it
        return Client(cluster), cluster, "local"
    try:
        client = Client(scheduler, timeout="20s")
    except (OSError, ValueError, TypeError) as exc:
        raise InputError(f"--scheduler {scheduler!r}: cannot connect: {exc}") from None
    return client, None, scheduler


def _lost_rows(items, why: str) -> list[dict]:
    """Rows for points whose task Dask gave up on: inconclusive, with the reason."""
    from .task import RESULT_COLUMNS, _base_row

    rows = []
    for index, key, params_dict in items:
        row = _base_row(index, key, params_dict, code_version())
        for column in RESULT_COLUMNS:
            row[column] = None
        row.update(verdict=INCONCLUSIVE, error=why, seconds=None)
        rows.append(row)
    return rows


async def _end_worker_process() -> None:  # pragma: no cover - runs on a worker, ends it
    # a coroutine: Dask runs it on the worker's event loop without waiting for an answer
    os._exit(75)


def _restart(client, workers) -> None:
    """End the worker processes that ran a timed-out analysis: its thread cannot be stopped
    otherwise. Their nannies start fresh ones (as for any worker that dies); a task in flight
    there is rerun elsewhere and its row stored once. Not waited for: a graceful restart waits
    for the busy thread, which may not return for minutes."""
    if not workers:
        return
    try:
        client.run(_end_worker_process, workers=list(workers), wait=False)
    except Exception as exc:  # noqa: BLE001 - best effort; the rows are already stored
        print(f"cno-analysis sweep: warning: could not end {', '.join(workers)} after a "
              f"time-out: {type(exc).__name__}: {exc}", file=sys.stderr)


def _write_summary(out: Path, summary: dict) -> None:
    write_atomic(out / store_mod.SUMMARY, dumps(summary) + "\n")


def prepare_output(out_dir, resume: bool) -> Path:
    """Refuse an unusable ``--out`` before any work; create it.

    Without ``--resume`` a directory that holds an earlier sweep's rows is refused (they would
    be lost): resume it or give another directory.
    """
    from ..outdir import check_output_dir

    out = check_output_dir(out_dir, kind="simulate")
    held = [n for n in (store_mod.RESULTS, store_mod.JOURNAL) if (out / n).exists()]
    if held and not resume:
        raise InputError(f"--out {os.fspath(out_dir)!r}: holds {held[0]} of an earlier sweep; "
                         "give --resume to keep its rows, or another directory")
    out.mkdir(parents=True, exist_ok=True)
    return out


def run_sweep(spec: SweepSpec, out_dir, *, scheduler: str | None = None,
              workers: int | None = None, resume: bool = False,
              progress: Progress | None = None,
              figures: bool = True, client=None) -> SweepResult:
    """Run every point of ``spec`` not yet stored and write results.parquet, summary.json and
    the figures to ``out_dir``.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : path
        Created if needed; see :func:`prepare_output`.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``); default an embedded
        ``LocalCluster`` of ``workers`` processes (default: one per CPU), one thread each.
    workers : int, optional
        LocalCluster: its number of worker processes. Scheduler: wait until this many workers
        have joined.
    resume : bool
        Keep the rows already stored whose key (point and code version) is one of this sweep's
        points and run only the others. Rows of other points or other code are moved to
        ``results.stale.parquet``.
    progress : callable, optional
        Receives the counter line (points done, rate, ETA) as
        :class:`cno_analysis.progress.Update` messages; ``None`` (default) is silent.
    client : dask.distributed.Client, optional
        Use this client (tests, notebooks) instead of starting one.

    Raises
    ------
    InputError
        Unusable output directory, scheduler or workers (before any point runs).
    """
    progress = checked(progress)
    t_start = time.monotonic()
    out = prepare_output(out_dir, resume)
    points = generate_points(spec)
    kept, stale = _resumed_rows(out, points, resume)
    metadata = _metadata(spec)
    rows = store_mod.RowStore(out, metadata, kept)
    todo: list[Point] = [p for p in points if p.key not in rows]
    progress = ProgressLine(len(points), progress)
    label, n_workers, computed, stopped = _compute(client, spec, todo, rows, progress,
                                                   len(kept), len(points), scheduler, workers)
    wall = time.monotonic() - t_start
    stored = list(rows.rows.values())
    verdicts = Counter(r["verdict"] for r in stored)
    summary = {
        "schema": SCHEMA, "points": len(points), "done": len(stored),
        "verdicts": {v: verdicts.get(v, 0) for v in (PASS, FAIL, INCONCLUSIVE)},
        "wall_time_s": wall, "points_per_s": computed / wall if wall > 0 else None,
        "scheduler": label, "workers": n_workers,
        "computed": computed, "resumed": len(kept), "stale": len(stale),
        "errors": sum(1 for r in stored if r.get("error")),
        "stopped": stopped,
        "analyses": list(spec.analyses), "axes": list(spec.fields),
        "code_version": code_version(),
    }
    written = _figures(out) if figures and stored else []
    summary["figures"] = [os.path.relpath(f, out) for f in written]
    _write_summary(out, summary)
    return SweepResult(summary, out, written)


def _resumed_rows(out: Path, points: list[Point], resume: bool) -> tuple[list, list]:
    """With ``resume``: the stored rows of this sweep's points (kept) and the others (stale,
    appended to ``results.stale.parquet``)."""
    wanted = {p.key for p in points}
    kept, stale = [], []
    if resume:
        for row in store_mod.read_rows(out):
            (kept if row.get("point_key") in wanted else stale).append(row)
    if stale:
        old = out / "results.stale.parquet"
        previous = store_mod.read_rows_file(old) if old.exists() else []
        store_mod.write_parquet(old, previous + stale, {"note": "rows of other points or code"})
    return kept, stale


def _compute(client, spec: SweepSpec, todo: list[Point], rows, progress: ProgressLine,
             n_kept: int, n_points: int, scheduler: str | None, workers: int | None):
    """Run ``todo`` (on a cluster of our own unless ``client`` is given); ``(label, n_workers,
    computed, stopped)``. The rows reach the file and the cluster closes whatever happens."""
    own_client = client is None
    cluster = None
    label = "local" if scheduler is None else scheduler
    n_workers = 0
    computed = 0
    stopped = None
    try:
        if todo:
            if own_client:
                client, cluster, label = _start(scheduler, workers)
            n_workers = _check_workers(client, workers if scheduler else None)
            try:
                computed = _run_points(client, spec, todo, rows, n_workers, progress,
                                       n_points - len(todo))
            except (OSError, TimeoutError, CancelledError) as exc:
                # the cluster went away (CommClosedError is an OSError): keep what is stored
                stopped = f"{type(exc).__name__}: {exc}"
                computed = len(rows.rows) - n_kept
    finally:
        try:
            rows.flush(force=True)   # also on Ctrl-C: every finished row reaches the file
        finally:
            rows.close()
        progress.close()
        if own_client and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return label, n_workers, computed, stopped


def _figures(out: Path) -> list:
    """The sweep's figures; a failure is a warning (the rows are the result)."""
    from .figures import write_figures

    try:
        return write_figures(out / store_mod.RESULTS, out / "figures")
    except Exception as exc:  # noqa: BLE001 - the rows are the result; figures are extra
        print(f"cno-analysis sweep: warning: figures not written: {type(exc).__name__}: "
              f"{exc}", file=sys.stderr)
        return []


def _run_points(client, spec: SweepSpec, todo: list[Point], rows, n_workers: int,
                progress: ProgressLine, already: int) -> int:
    from dask.distributed import as_completed

    size = batch_size(len(todo), n_workers, spec.analyses, spec.fields)
    batches = []
    for i in range(0, len(todo), size):
        chunk = todo[i:i + size]
        batches.append([(p.index, p.key, point_params_dict(spec.base, p.values))
                        for p in chunk])
    analyses = list(spec.analyses)

    attempts: dict[str, int] = {}

    def submit(items):
        first = items[0][1]
        attempts[first] = attempts.get(first, 0) + 1
        return client.submit(evaluate_packed, pack_batch(items), analyses, spec.timeout,
                             pure=False,
                             key=f"cno-sweep-{first[:16]}-{len(items)}-{attempts[first]}")

    futures = {submit(items): items for items in batches}
    computed = 0
    done = already
    progress.update(done, force=True)
    from distributed import KilledWorker

    queue = as_completed(list(futures))
    for fut in queue:
        items = futures.pop(fut)
        try:
            batch = fut.result()
        except KilledWorker as exc:
            # Dask gives up after a few worker deaths; ours (ending a timed-out worker) can
            # hit a point that merely ran next on it, so it gets fresh chances first
            if attempts[items[0][1]] < RESUBMIT_KILLED:
                again = submit(items)
                futures[again] = items
                queue.add(again)
                fut.release()
                continue
            batch = _lost_rows(items, f"the workers running this point died "
                                      f"({type(exc).__name__}: {exc})")
        timed_out = any(r.get("timed_out") for r in batch)
        # asked only after a time-out (a round trip to the scheduler a task otherwise); the
        # future is still held, so the scheduler still knows where it ran
        holders = list(client.who_has([fut]).get(fut.key, ())) if timed_out else []
        new = rows.add(batch)
        computed += new
        done += new
        rows.flush()
        progress.update(done)
        fut.release()
        if timed_out:
            _restart(client, holders)
            rest = [it for it in items if it[1] not in rows]
            if rest:
                again = submit(rest)
                futures[again] = rest
                queue.add(again)
    progress.update(done, force=True)
    return computed
