"""Speed of ``repair`` on the paper's Fig. 5 set (issue 15, goal < 60 s on this machine).

Baseline measured in the same run: one ``check`` of the Fig. 5 set (what a user repairing by
hand pays per trial). Prints the wall time of ``repair``, the number of whole ``check`` runs
and scenario-only screens it made, and the ratio repair time / one check.

Three repairs of Fig. 5:
- the default free fields (potential, alpha1, k, gamma), the start drawn without overlaps
  (``scenario.redraw_overlaps``, the default): the issue's case;
- the literal overlapping draw (``redraw_overlaps = false``), default free fields: refused at
  once, because two robots start closer than 2 robot_radius at t = 0;
- the literal draw, default free fields plus ``scenario.initial_region`` (spread the start).

Run: ``python benchmarks/bench_repair.py``. Each repair starts with an empty check cache.
"""

from __future__ import annotations

import time

from cno_analysis.check import run_check
from cno_analysis.params import DEFAULT
from cno_analysis.repair import DEFAULT_FREE, repair
from cno_analysis.repair import search

GOAL_S = 60.0


LITERAL = DEFAULT.replace(scenario={"redraw_overlaps": False})


def timed_repair(params, free):
    search._CHECK_CACHE.clear()
    t0 = time.perf_counter()
    res = repair(params, free=free)
    return time.perf_counter() - t0, res


def main() -> None:
    run_check(DEFAULT)   # warm: imports, compiled kernels, tracking certificate store
    t0 = time.perf_counter()
    base = run_check(DEFAULT)
    t_check = time.perf_counter() - t0
    print(f"baseline: one check of the Fig. 5 set: {t_check:.2f} s (verdict {base.verdict})")
    for label, params, free in (
            ("default free fields", DEFAULT, None),
            ("literal start, default free fields", LITERAL, None),
            ("literal start, default + scenario.initial_region", LITERAL,
             list(DEFAULT_FREE) + ["scenario.initial_region"])):
        t, res = timed_repair(params, free)
        print(f"repair ({label}): {t:.1f} s, found = {res.found}, distance "
              f"{res.distance:.4g}, {res.check_calls} check runs + {res.scenario_runs} scenario "
              f"screens, {len(res.rounds)} rounds; ratio to one check {t / t_check:.1f}x; "
              f"goal < {GOAL_S:g} s: {'met' if t < GOAL_S else 'NOT met'}")
        if not res.found:
            print(f"  reason: {res.reason}")


if __name__ == "__main__":
    main()
