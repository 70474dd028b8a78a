"""The per-point task of a sweep: ``check``'s own code on one parameter set, as one row.

A worker imports this module (tasks name :func:`evaluate_batch` by reference, never a pickled
closure of the CLI) and runs :func:`cno_analysis.check.run_check` restricted to the SPEC's
analyses: the same providers, the same verdict, no second implementation. A point that breaks a
parameter rule, raises or exceeds its time limit is still a row, with verdict ``inconclusive``
and the reason in ``error``. CasADi functions and compiled kernels are cached per process
(``functools.cache`` in :mod:`cno_analysis.model`), so each worker builds them once.
"""

from __future__ import annotations

import ctypes
import functools
import math
import pickle
import sys
import threading
import time
from typing import Any

from ..errors import ParameterError
from ..status import INCONCLUSIVE

__all__ = ["RESULT_COLUMNS", "evaluate_point", "evaluate_batch", "evaluate_packed",
           "pack_batch", "parameter_columns"]

#: The main numbers of each analysis (docs/interface.md s. 8), read from ``check``'s sections:
#: column -> (analysis, section key, field, type).
RESULT_COLUMNS: dict[str, tuple[str, str, str, type]] = {
    "pair.spacing": ("pair", "pair", "spacing", float),
    "scalability.h_stable": ("scalability", "scalability", "h_stable", bool),
    "scalability.with_cutoff": ("scalability", "scalability", "with_cutoff", str),
    # extension: the cut-off potential the controller descends, which decides the check
    "scalability.controller": ("scalability", "scalability", "controller", str),
    "formation.min_spacing": ("formation", "formation", "min_spacing", float),
    "tracking.d": ("tracking", "tracking", "d", float),      # or tracking.analytic
    "tracking.delta": ("tracking", "tracking", "delta", float),
    "scenario.collisions": ("scenario", "scenario", "collisions", int),
    # the collision probability over seeded starts (docs/interface.md s. 2, scenario.safety)
    "safety.upper_bound": ("safety", "scenario", "safety.upper_bound", float),
    "safety.rate": ("safety", "scenario", "safety.rate", float),
}


@functools.cache
def _parameter_columns() -> dict[str, type]:
    from .spec import sweepable_fields

    return sweepable_fields()


def parameter_columns() -> dict[str, type]:
    """Every swept-able parameter field: each row carries the whole parameter set."""
    return dict(_parameter_columns())


#: The order a point runs its analyses in: quick ones first, so a slow one that times out
#: (and keeps its thread busy until the worker restarts) delays as few others as possible.
#: The verdict does not depend on it: check's providers are independent and combined alike.
RUN_ORDER = ("audit", "pair", "theorem1", "scalability.verdict", "tracking.analytic",
             "scalability", "tracking", "formation", "scenario", "safety")


def scalability_verdict_section(params):
    """The sweep analysis ``scalability.verdict``: the H-stability classification that check's
    ``scalability`` section reports (:func:`cno_analysis.formation.scalability.h_stability`,
    the same call), without that section's spacing-vs-N curve (0.3 s to minutes a point).

    Its check ``scalability.h_stability`` has the status check gives it
    (:func:`~cno_analysis.formation.scalability.h_stability_status`, which is all that status
    depends on); the detail says that no curve was computed.
    """
    from ..formation import scalability as scl
    from ..status import Check, CheckSection

    h = scl.h_stability(params.potential)
    data = {"h_stable": h.h_stable, "verdict": h.verdict,
            **{k: v for k, v in h.to_dict().items() if k not in ("h_stable", "verdict")}}
    status, verdict = scl.h_stability_status(h, params.potential.sensing_distance)
    return CheckSection("scalability", data, [Check(
        "scalability.h_stability", status,
        f"{verdict} (sweep analysis scalability.verdict: no spacing curve)")])


def tracking_analytic_section(params):
    """The sweep analysis ``tracking.analytic``: check's ``tracking`` section
    (:func:`cno_analysis.check.tracking_section.check_section`, the same call) without the adversary's
    simulated worst case (3-8 s a point): the certified bound d, delta of (eq. 5) and its checks
    ``tracking.certificate``, ``tracking.analytic`` and ``tracking.sampled_linear``, the closed
    forms, the linearisation and the LMI; no ``tracking.simulation`` check.
    """
    from ..check.tracking_section import check_section

    return check_section(params, simulate=False)


def safety_section(params):
    """The sweep analysis ``safety``: check's ``scenario`` section, whose ``safety`` object is
    the collision probability over seeded starts (:mod:`cno_analysis.safety`), under the name
    of what it decides; its runs are serial inside the point's worker (no number depends on it).
    """
    from ..check.scenario_section import section

    return section(params)


#: Sweep-only analyses: a documented part of one of check's providers, under its own name.
SWEEP_PROVIDERS = [("scalability.verdict", scalability_verdict_section, ("scalability",)),
                   ("tracking.analytic", tracking_analytic_section, ("tracking",)),
                   ("safety", safety_section, ("scenario",))]


def _providers(analyses):
    from ..check import PROVIDERS

    chosen = [p for p in list(PROVIDERS) + SWEEP_PROVIDERS if p[0] in analyses]
    rank = {name: i for i, name in enumerate(RUN_ORDER)}
    return sorted(chosen, key=lambda p: rank.get(p[0], len(RUN_ORDER)))


def _run_one(params, provider, timeout: float):
    """``run_check`` on one provider in a thread, waiting at most ``timeout`` seconds.

    Returns ``(CheckResult or None, seconds)``; ``None`` when it timed out. Python cannot stop
    the thread: the driver restarts the worker process that reports a time-out
    (``runner._restart``), which ends it.
    """
    from ..check import run_check

    box: dict[str, Any] = {}

    def work():
        try:
            box["result"] = run_check(params, providers=[provider])
        except BaseException as exc:  # noqa: BLE001 - run_check records analysis errors itself
            box["error"] = exc

    t0 = time.perf_counter()
    thread = threading.Thread(target=work, name=f"sweep-{provider[0]}", daemon=True)
    thread.start()
    thread.join(timeout)
    seconds = time.perf_counter() - t0
    if thread.is_alive():
        return None, seconds
    if "error" in box:
        raise box["error"]
    return box["result"], seconds


def _number(value, typ):
    """A section value as the column's type; ``None`` for a missing or non-numeric one."""
    if value is None:
        return None
    if typ is bool:
        return bool(value) if isinstance(value, bool) else None
    if typ is str:
        return str(value)
    if isinstance(value, str):   # check's JSON spelling of +-inf
        value = {"inf": math.inf, "-inf": -math.inf}.get(value)
        if value is None:
            return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return int(value) if typ is int else float(value)


def _base_row(point_index: int, key: str, params_dict: dict, version: str) -> dict:
    row: dict[str, Any] = {"point_index": point_index, "point_key": key,
                           "code_version": version}
    for field, typ in _parameter_columns().items():
        section, name = field.split(".", 1)
        value = params_dict.get(section, {}).get(name)
        row[field] = _number(value, typ)
    return row


def _empty_row(point_index: int, key: str, params_dict: dict, analyses, version: str) -> dict:
    row = _base_row(point_index, key, params_dict, version)
    for column in RESULT_COLUMNS:
        row[column] = None
    for analysis in analyses:
        row[f"seconds.{analysis}"] = None
    return row


class _BatchRun:
    """The analyses of a batch of points, one after another in one thread.

    The task's thread only watches the clock of the analysis running now (it wakes every
    :data:`POLL_S` at most), instead of handing each analysis to a fresh thread: a thread
    start and a GIL hand-over per analysis cost more than pair + theorem1 themselves (about
    1.5 ms a point). After a time-out it is cancelled: it stops before its next analysis.
    """

    def __init__(self, jobs):
        self.jobs = jobs            # [(Params or None, providers)] in the batch's order
        self.results: dict[tuple[int, int], tuple] = {}   # (point, step) -> (result, exc, s)
        self.current: tuple[int, int, float] | None = None
        self.cancelled = False
        self.done = threading.Event()

    def run(self) -> None:
        from ..check import run_check

        try:
            for i, (params, providers) in enumerate(self.jobs):
                for j, provider in enumerate(providers if params is not None else ()):
                    if self.cancelled:
                        return
                    t0 = time.perf_counter()
                    self.current = (i, j, t0)
                    result, error = None, None
                    try:
                        result = run_check(params, providers=[provider])
                    except BaseException as exc:  # noqa: BLE001 - run_check records the rest
                        error = exc
                    self.results[(i, j)] = (result, error, time.perf_counter() - t0)
                    self.current = None
        finally:
            self.done.set()

    def watch(self, timeout: float) -> tuple[int, int] | None:
        """Wait until every analysis ran, or one ran longer than ``timeout``: its (point,
        step), and the run is cancelled."""
        poll = min(POLL_S, max(timeout / 4, 1e-3))
        while not self.done.wait(poll):
            cur = self.current
            if cur is not None and time.perf_counter() - cur[2] > timeout:
                self.cancelled = True
                return cur[0], cur[1]
        return None


#: Seconds between two looks at the clock of the running analysis (a time-out is noticed at
#: most this late).
POLL_S = 0.05


#: glibc mallopt parameters (malloc.h) and the values a sweep worker runs with.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_BYTES = 32 * 2 ** 20      # glibc's largest dynamic threshold (64-bit)
_TRIM_THRESHOLD_BYTES = 128 * 2 ** 20


@functools.cache
def _tune_allocator() -> bool:
    """Let glibc reuse freed memory for numpy's large temporaries in this worker process.

    Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which freezes glibc's
    mmap threshold at 128 kB: every array above it (the 4000- and 20001-point grids of the
    pair and tracking analyses) is then a fresh mmap, zeroed page by page, and the analyses
    take about twice the CPU time they take in ``check``. Raising both thresholds (once, per
    process) restores the reuse; the numbers computed do not depend on it. Returns whether
    glibc accepted them (False on other C libraries: nothing to do there).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES))


def _evaluate(items, analyses, timeout: float) -> list[dict]:
    from .. import params as params_mod
    from .points import code_version

    _tune_allocator()
    version = code_version()
    providers = _providers(analyses)
    rows, jobs, parse_s = [], [], []
    for index, key, params_dict in items:
        row = _empty_row(index, key, params_dict, analyses, version)
        t0 = time.perf_counter()
        try:
            params = params_mod.from_dict(params_dict)
        except ParameterError as exc:   # a combination of axis values breaks a cross-field rule
            row.update(verdict=INCONCLUSIVE, error=f"invalid parameter set: {exc}",
                       timed_out=None, seconds=time.perf_counter() - t0)
            params = None
        rows.append(row)
        jobs.append((params, providers))
        parse_s.append(time.perf_counter() - t0)
    run = _BatchRun(jobs)
    thread = threading.Thread(target=run.run, name="sweep-batch", daemon=True)
    thread.start()
    stuck = run.watch(timeout)
    last = len(items) if stuck is None else stuck[0] + 1
    for i in range(last):
        params = jobs[i][0]
        if params is None:
            continue
        _fill(rows[i], params, providers, run.results, i, stuck, timeout, parse_s[i])
    # after a time-out the rest of the batch is not run here: its thread is still busy, so
    # the driver ends this worker and submits the remaining points again
    return rows[:last]


def _fill(row, params, providers, results, i, stuck, timeout, parse_s) -> None:
    """Complete ``row`` from the analyses of point ``i``: as run_check combines them."""
    from ..check import unfinished_section
    from ..status import Check, combine

    checks, sections, timed_out = [], {}, []
    seconds = parse_s
    for j, provider in enumerate(providers):
        name = provider[0]
        if stuck is not None and (i, j) == stuck:
            result, error, secs = None, None, None
        elif stuck is not None and i == stuck[0] and j > stuck[1]:
            # the batch thread is stuck: this point's later analyses get threads of their own
            try:
                result, secs = _run_one(params, provider, timeout)
                error = None
            except BaseException as exc:  # noqa: BLE001
                result, error, secs = None, exc, 0.0
        else:
            result, error, secs = results[(i, j)]
        if error is not None:   # only an interrupt or SystemExit gets past run_check
            row.update(verdict=INCONCLUSIVE, seconds=seconds + secs, timed_out=None,
                       error=f"point did not finish: {type(error).__name__}: {error}")
            return
        if result is None:
            # the convention of run_check for an analysis that did not finish
            why = f"analysis did not finish: timed out after {timeout:g} s (sweep.timeout)"
            timed_out.append(name)
            checks.append(Check(name, INCONCLUSIVE, why))
            for key in (provider[2] if len(provider) > 2 else ()):
                sections[key] = unfinished_section(key, params, why)
            seconds += timeout if secs is None else secs
            row[f"seconds.{name}"] = timeout if secs is None else secs
            continue
        row[f"seconds.{name}"] = secs
        seconds += secs
        checks.extend(result.checks)
        sections.update(result.sections)
    # run_check combines the checks of independent providers the same way
    row["verdict"] = combine(c.status for c in checks)
    for check in checks:
        row[f"status.{check.name}"] = check.status
    for column, (analysis, section, name, typ) in RESULT_COLUMNS.items():
        if section in sections:
            value = sections[section]
            for part in name.split("."):   # "safety.upper_bound": a key of a nested object
                value = value.get(part) if isinstance(value, dict) else None
            row[column] = _number(value, typ)
    errors = [f"{c.name}: {c.detail}" for c in checks
              if c.status == INCONCLUSIVE and "analysis did not finish" in c.detail]
    row["error"] = "; ".join(errors) if errors else None
    row["timed_out"] = ",".join(timed_out) if timed_out else None
    row["seconds"] = seconds


def evaluate_point(point_index: int, key: str, params_dict: dict, analyses,
                   timeout: float) -> dict:
    """One row: the parameters, ``verdict``, ``status.<check>``, the main numbers, ``error``,
    ``seconds`` and ``seconds.<analysis>``.

    Parameters
    ----------
    point_index, key : int, str
        The point's place in the sweep and its resume key (:func:`.points.point_key`).
    params_dict : dict
        The point's whole parameter set, as sections (validated here).
    analyses : sequence of str
        Names of :data:`cno_analysis.check.PROVIDERS` to run, in check's order.
    timeout : float
        Seconds per analysis; one that takes longer is an ``inconclusive`` check named after
        the analysis (as ``run_check`` records an analysis that raised), the others still run.
    """
    return _evaluate([(point_index, key, params_dict)], analyses, timeout)[0]


def evaluate_batch(items, analyses, timeout: float) -> list[dict]:
    """Rows of several points (one Dask task per batch, so the per-task overhead of the
    scheduler is paid once per batch). ``items`` are ``(index, key, params_dict)``; each row
    is :func:`evaluate_point`'s.

    Stops after a point that timed out: its computation still runs in this process, so the
    driver restarts the worker and submits the rest of the batch again.
    """
    return _evaluate(items, analyses, timeout)


def pack_batch(items) -> bytes:
    """``items`` as one opaque value for a Dask task (:func:`evaluate_packed`): Dask walks
    the nested arguments of every task looking for keys, which cost the driver about 0.3 ms a
    point for the parameter dicts. Data only (pickle of dicts, lists and numbers), no code."""
    return pickle.dumps(list(items), protocol=pickle.HIGHEST_PROTOCOL)


def evaluate_packed(packed: bytes, analyses, timeout: float) -> list[dict]:
    """:func:`evaluate_batch` of the items packed by :func:`pack_batch` (the driver's own)."""
    return _evaluate(pickle.loads(packed), analyses, timeout)
