"""Benchmark: the certified tracking bound against the strongest simulated targets found, for
several gain ratios, both feed-forward variants, in one run.

For each (k / gamma, variant): the certified d (interval-proved), the worst lim sup rho of
check's own search (lines, circles, hold-angle, pursuit-and-pass-through) and of the numerical
optimiser over periodic bang-bang strategies (Nelder-Mead, 3 starts x 40 evaluations on the
full unicycle), the time each took, and d / worst (>= 1 is required: soundness; close to 1 is
tightness). gamma = 5, W = 1 (every number scales with W / gamma at fixed k / gamma).

Run: ``.venv/bin/python benchmarks/bench_adversary.py [--quick]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from cno_analysis.params import DEFAULT
from cno_analysis.tracking import adversary, analysis as checks


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="two ratios, 1 start x 15 evaluations")
    args = ap.parse_args(argv)
    ratios = (0.2, 1.0) if args.quick else (0.1, 0.2, 0.5, 1.0, 2.0, 5.0)
    starts, evals = (1, 15) if args.quick else (3, 40)
    print(f"{'k/gamma':>7} {'ff':>5} {'d':>8} {'search':>8} {'s':>5} {'periodic':>8} {'s':>5} "
          f"{'d/worst':>7}")
    for r in ratios:
        for ff in ("exact", "none"):
            tr = dataclasses.replace(DEFAULT.tracking, k=5.0 * r, gamma=5.0, feedforward=ff)
            b = checks.certified_bound(tr, 1.0)
            t0 = time.perf_counter()
            search = adversary.worst_case_search(tr, 1.0).limsup_rho
            t1 = time.perf_counter()
            per = adversary.optimise_periodic(tr, 1.0, starts=starts, max_evals=evals)
            t2 = time.perf_counter()
            worst = max(search, per["limsup_rho"])
            d = b.d if b.status == "pass" else float("nan")
            print(f"{r:7.2f} {ff:>5} {d:8.4f} {search:8.4f} {t1 - t0:5.1f} "
                  f"{per['limsup_rho']:8.4f} {t2 - t1:5.1f} {d / worst:7.3f}")


if __name__ == "__main__":
    main()
