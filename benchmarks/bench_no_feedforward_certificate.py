"""Benchmark: the two builders of the no-feed-forward rho p certificate, the cosine-series LP
(``cno_analysis.certify.cosine_lp``, the default) against the degree-4 SOS program
(``cno_analysis.certify.sos``, the fallback), each followed by the same interval proof.

For each (k, gamma) -- the paper's k = gamma = 5, the README's k = 2 and 10, and random sets
with k / gamma log-uniform in [0.03, 100] and gamma in [0.1, 20] (seed fixed) -- prints the
proved d at W = 1 (or "-" when not proved), the wall time of build + proof for each, and the
ratios d_LP / d_SOS and t_LP / t_SOS. Nothing is read from or written to the proposal store.
The times are of one cold build each on the shared 2-core machine (no repeats: the builders
are deterministic and the ratio, not the absolute time, is the figure to quote).

Run: ``.venv/bin/python benchmarks/bench_no_feedforward_certificate.py [--random N]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from cno_analysis.certify import cosine_lp, sos
from cno_analysis.certify.problem import TrackingProblem


def _timed(build, problem):
    t0 = time.perf_counter()
    proof = build(problem)
    dt = time.perf_counter() - t0
    ok = proof is not None and proof.status == "pass"
    return (proof.d_unit if ok else None), dt


def _lp(problem):
    return cosine_lp.certify_cosine_lp(problem)[1]


def _sos(problem):
    return sos.certify_ultimate_bound(problem).proof


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=6, help="random (k, gamma) sets (default 6)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    sets = [(5.0, 5.0), (2.0, 5.0), (10.0, 5.0)]
    for _ in range(args.random):
        r = math.exp(rng.uniform(math.log(0.03), math.log(100.0)))
        g = math.exp(rng.uniform(math.log(0.1), math.log(20.0)))
        sets.append((r * g, g))
    print(f"{'k':>9} {'gamma':>9} {'k/gamma':>8} | {'d LP':>10} {'t LP s':>7} | "
          f"{'d SOS':>10} {'t SOS s':>7} | {'d ratio':>7} {'t ratio':>7}")
    for k, g in sets:
        problem = TrackingProblem(k, g, "none", 1.0)
        d_lp, t_lp = _timed(_lp, problem)
        d_sos, t_sos = _timed(_sos, problem)

        def fmt(d):
            return f"{d:10.4g}" if d is not None else f"{'-':>10}"

        ratio = f"{d_lp / d_sos:7.3f}" if d_lp and d_sos else f"{'-':>7}"
        print(f"{k:9.4g} {g:9.4g} {k / g:8.3g} | {fmt(d_lp)} {t_lp:7.2f} | {fmt(d_sos)} "
              f"{t_sos:7.2f} | {ratio} {t_lp / t_sos:7.2f}", flush=True)


if __name__ == "__main__":
    main()
