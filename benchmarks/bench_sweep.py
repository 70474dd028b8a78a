"""Throughput of ``cno-analysis sweep`` (issue 14): points per second with 1 and 2 workers.

Baseline measured in the same run: the serial loop a user writes today, ``run_check`` on each
point in one process with no Dask (what a shell loop over ``check`` does, minus the process
start). Then the same points as a sweep on an embedded LocalCluster with 1 and with 2 worker
processes (cluster start-up timed apart; each sweep writes its Parquet file and summary as the
CLI does; the figures, drawn once at the end whatever the number of points, are timed apart).
Prints points/s, the ratio of 2 workers to 1, and each to the serial loop, the CPU time per
point (workers' and driver's; less sensitive to the other processes sharing the cores than the
wall time) and the machine load.

Run: ``python benchmarks/bench_sweep.py [--points N] [--analyses pair,theorem1,...]``.
Goal (issue 14): >= 200 points/s per worker for the cheap analyses, 2 workers >= 1.7 x one.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import tempfile
import time
from pathlib import Path

from cno_analysis import params as params_mod
from cno_analysis.check import PROVIDERS, run_check
from cno_analysis.sweep import generate_points, loads
from cno_analysis.sweep.points import point_params_dict
from cno_analysis.sweep.runner import run_sweep
from cno_analysis.sweep.task import SWEEP_PROVIDERS

#: The cheap analyses of issue 14: pair, theorem1, the scalability verdict, analytic tracking.
CHEAP = "pair,theorem1,scalability.verdict,tracking.analytic"


def spec_text(n_points: int, analyses) -> str:
    side = max(2, int(math.ceil(math.sqrt(n_points))))
    quoted = ", ".join(f'"{a}"' for a in analyses)
    return (f"[sweep]\nanalyses = [{quoted}]\n[axes]\n"
            f'"potential.c_r" = {{ log_range = [0.5, 20.0, {side}] }}\n'
            f'"potential.l_r" = {{ range = [0.02, 0.9, {side}] }}\n')


def serial(spec) -> tuple[float, float]:
    """(points/s, CPU s a point) of run_check in a loop in this process."""
    providers = [p for p in PROVIDERS + SWEEP_PROVIDERS if p[0] in spec.analyses]
    pts = generate_points(spec)
    run_check(params_mod.from_dict(point_params_dict(spec.base, pts[0].values)),
              providers=providers)   # warm the per-process caches, as a worker is warm
    t0, c0 = time.perf_counter(), time.process_time()
    for p in pts:
        run_check(params_mod.from_dict(point_params_dict(spec.base, p.values)),
                  providers=providers)
    return len(pts) / (time.perf_counter() - t0), (time.process_time() - c0) / len(pts)


def _worker_cpu(client) -> float:
    return sum(client.run(time.process_time).values())


def on_cluster(spec, n_workers: int) -> dict:
    from dask.distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0",
                           silence_logs=logging.ERROR)
    client = Client(cluster)
    startup = time.perf_counter() - t0
    try:
        # warm every worker (imports, CasADi functions) on a small sweep, not timed
        warm = loads(spec.source_text.replace("range = [0.02, 0.9,", "range = [0.3, 0.4,")
                     .replace("log_range = [0.5, 20.0,", "log_range = [1.0, 2.0,"))
        with tempfile.TemporaryDirectory() as d:
            run_sweep(warm, Path(d) / "w", client=client, figures=False)
            w0, c0 = _worker_cpu(client), time.process_time()
            t0 = time.perf_counter()
            result = run_sweep(spec, Path(d) / "out", client=client, figures=False)
            wall = time.perf_counter() - t0
            worker_cpu = _worker_cpu(client) - w0
            driver_cpu = time.process_time() - c0
            t0 = time.perf_counter()
            from cno_analysis.sweep.figures import write_figures

            n_fig = len(write_figures(Path(d) / "out" / "results.parquet", Path(d) / "figs"))
            fig_s = time.perf_counter() - t0
        assert result.complete
        n = result.summary["points"]
        return {"rate": n / wall, "startup": startup, "worker_cpu": worker_cpu / n,
                "driver_cpu": driver_cpu / n, "figures_s": fig_s, "n_figures": n_fig}
    finally:
        client.close()
        cluster.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=2000)
    parser.add_argument("--analyses", default=CHEAP)
    args = parser.parse_args()
    analyses = args.analyses.split(",")
    spec = loads(spec_text(args.points, analyses))
    print(f"{spec.n_points} points, analyses {', '.join(spec.analyses)}; "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start")
    base, base_cpu = serial(spec)
    print(f"serial run_check loop (baseline): {base:8.1f} points/s "
          f"({base_cpu * 1e3:.2f} ms CPU a point)")
    rates = {}
    for n in (1, 2):
        r = on_cluster(spec, n)
        rates[n] = r["rate"]
        print(f"sweep, {n} worker(s):              {r['rate']:8.1f} points/s "
              f"({r['rate'] / n:.1f} per worker; {r['rate'] / base:.2f} x serial; CPU a point "
              f"{r['worker_cpu'] * 1e3:.2f} ms in workers + {r['driver_cpu'] * 1e3:.2f} ms "
              f"driver and scheduler; cluster start {r['startup']:.1f} s; then "
              f"{r['n_figures']} figures in {r['figures_s']:.1f} s)")
    print(f"2 workers / 1 worker: {rates[2] / rates[1]:.2f} (goal >= 1.7); per worker goal "
          f">= 200 points/s: {'met' if min(rates[1], rates[2] / 2) >= 200 else 'not met'}")
    print(f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
