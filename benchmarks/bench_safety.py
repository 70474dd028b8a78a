"""Collision-probability study: 200 seeded runs of the default scenario on 1 and 2 workers.

Issue 25's goal: 200 runs of the default 20-robot, 10 s scenario (the paper's Fig. 5 set) in
<= 30 s on 2 workers. Baseline measured in the same run: the loop a user writes today,
``simulate`` on each seed in turn (frames kept, no step-limit check). Assumptions: the default
set (dt = 0.01, 1000 steps, compiled backend), one look at 200 runs (``first_look = 200``, so
no early stop shortens the study), warm kernel cache.

Run: ``.venv/bin/python benchmarks/bench_safety.py [--runs 200]``.
"""

from __future__ import annotations

import argparse
import time

from cno_analysis.params import DEFAULT
from cno_analysis.safety import collisions
from cno_analysis.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=200)
    args = ap.parse_args()
    p = DEFAULT.replace(safety={"runs": args.runs, "first_look": args.runs})
    simulate(p)   # warm the kernel cache
    t0 = time.perf_counter()
    for s in range(args.runs):
        simulate(p.replace(scenario={"seed": s}))
    baseline = time.perf_counter() - t0
    print(f"baseline: {args.runs} x simulate in a loop: {baseline:.1f} s")
    results = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        study = collisions.collision_study(p, workers=workers)
        dt = time.perf_counter() - t0
        results[workers] = study
        print(f"collision_study, {workers} worker(s): {len(study.runs)} runs in {dt:.1f} s "
              f"(ratio to baseline {dt / baseline:.2f}); {study.collided_runs} collided, "
              f"upper bound {study.decision.upper:.4f}")
    same = results[1].runs == results[2].runs
    print(f"1 and 2 workers give identical runs: {same}; goal <= 30 s on 2 workers")


if __name__ == "__main__":
    main()
