"""Wall time of ``check`` over a corpus of random parameter sets (issue 11, item 3).

100 parameter sets drawn with a fixed seed from these ranges (log-uniform where marked):

    potential.c_a       [0.5, 3]     log      potential.l_a  [0.2, 2]
    potential.c_r       [0.5, 20]    log      potential.l_r  [0.05, 1.5]  (|l_r - l_a| > 0.02)
    potential.sensing_distance  inf for half the sets, else [0.3, 3] * sqrt(max(l_a, l_r))
    formation.alpha1    [0.05, 2]    log      formation.n_robots  [2, 50]  log (integer)
    tracking.feedforward  "exact" or "none", half each; every other field at its default.

Each set is checked in this process (``run_check``, warm: the one-time import and CasADi code
generation, ~1-2 s, are paid once before the clock starts; a cold ``cno-analysis check`` adds
them). Printed: median, p95 and max of the check time, the verdict and status counts, the five
slowest sets with their per-analysis times, and the ratio to a baseline measured in the same
run: ``check`` of the embedded default set (20 robots, Fig. 5), the median of 3. Wall and
process CPU times are both printed: ``check`` runs on one thread, so on a shared machine the
CPU time is what it would take on an idle one, and the load average is printed with it.

Goal (issue 11): median < 3 s, p95 < 5 s, max < 15 s for n_robots <= 50.

``--bfgs K`` also compares, on the sets without cut-off and with N <= 6, the lowest Phi the
formation search reports with the best of K random-start scipy BFGS runs on a Phi typed out by
hand (issue 11, item 4 asks for 200; the test suite runs 40 on four sets).

Run: ``python benchmarks/bench_check_corpus.py [--sets 100] [--seed 11] [--bfgs 200]
[--bfgs-only]``.
"""

from __future__ import annotations

import argparse
import collections
import math
import os
import statistics
import time

import numpy as np


def random_sets(count: int, seed: int):
    from cno_analysis.params import DEFAULT

    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        logu = lambda lo, hi: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))  # noqa: E731
        c_a, l_a = logu(0.5, 3.0), float(rng.uniform(0.2, 2.0))
        c_r, l_r = logu(0.5, 20.0), float(rng.uniform(0.05, 1.5))
        while abs(l_r - l_a) <= 0.02:
            l_r = float(rng.uniform(0.05, 1.5))
        s_d = (math.inf if k % 2 == 0 else
               float(rng.uniform(0.3, 3.0)) * math.sqrt(max(l_a, l_r)))
        alpha1 = logu(0.05, 2.0)
        n = int(round(logu(2, 50)))
        ff = "exact" if (k // 2) % 2 == 0 else "none"
        p = DEFAULT.replace(potential={"c_a": c_a, "l_a": l_a, "c_r": c_r, "l_r": l_r,
                                       "sensing_distance": s_d},
                            formation={"alpha1": alpha1, "n_robots": n},
                            tracking={"feedforward": ff})
        out.append(p)
    return out


def timed_check(params):
    from cno_analysis import check

    per = {}
    checks = []
    c0 = time.process_time()
    t0 = time.perf_counter()
    for name, fn, keys in check.PROVIDERS:
        t = time.perf_counter()
        res = check.run_check(params, providers=[(name, fn, keys)])
        per[name] = time.perf_counter() - t
        checks.extend(res.checks)
    from cno_analysis.status import combine

    wall = time.perf_counter() - t0
    return wall, combine(c.status for c in checks), checks, per, time.process_time() - c0


def describe(p) -> str:
    q = p.potential
    return (f"N={p.formation.n_robots} c_a={q.c_a:.3g} l_a={q.l_a:.3g} c_r={q.c_r:.3g} "
            f"l_r={q.l_r:.3g} s_d={q.sensing_distance:.3g} alpha1={p.formation.alpha1:.3g} "
            f"ff={p.tracking.feedforward}")


def bfgs_compare(sets, runs: int, seed: int):
    from scipy.optimize import minimize

    from cno_analysis.formation import equilibrium as E

    def phi(x, q, a1):
        P = x.reshape(-1, 2)
        i, j = np.triu_indices(P.shape[0], 1)
        r2 = np.sum((P[i] - P[j]) ** 2, axis=1)
        u = q.c_r * np.exp(-r2 / q.l_r) - q.c_a * np.exp(-r2 / q.l_a)
        return float(np.sum(P * P)) / (2 * a1) + float(np.sum(u))

    rng = np.random.default_rng(seed)
    worst = -math.inf
    n_cmp = 0
    for p in sets:
        q, n, a1 = p.potential, p.formation.n_robots, p.formation.alpha1
        if math.isfinite(q.sensing_distance) or n > 6:
            continue
        eq = E.solve_equilibrium(q, n, a1, seed=0)
        if not eq.success:
            print(f"  search not converged: {describe(p)}")
            continue
        lowest = min(m["phi_continuous"] for m in eq.minima)
        best = min(float(minimize(phi, rng.uniform(-2, 2, 2 * n), args=(q, a1), method="BFGS",
                                  options={"gtol": 1e-8}).fun) for _ in range(runs))
        gap = (lowest - best) / max(1.0, abs(best))
        worst = max(worst, gap)
        n_cmp += 1
        flag = "  <-- search above BFGS" if gap > 1e-9 else ""
        print(f"  {describe(p)}: search {lowest:.10g}, best of {runs} BFGS {best:.10g}{flag}")
    print(f"BFGS comparison on {n_cmp} sets: largest (search - BFGS) / max(1, |BFGS|) = "
          f"{worst:.3g} (<= 1e-9 means the search never reported a higher lowest Phi)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", type=int, default=100)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--bfgs", type=int, default=0)
    ap.add_argument("--bfgs-only", action="store_true", help="skip the timing, only compare")
    args = ap.parse_args()
    if args.bfgs_only:
        bfgs_compare(random_sets(args.sets, args.seed), args.bfgs or 200, args.seed)
        return
    from cno_analysis.params import DEFAULT

    timed_check(DEFAULT)                         # warm: imports, generated C, caches
    load0 = os.getloadavg()[0]
    base_runs = [timed_check(DEFAULT) for _ in range(3)]
    base = statistics.median(r[0] for r in base_runs)
    base_cpu = statistics.median(r[4] for r in base_runs)
    sets = random_sets(args.sets, args.seed)
    rows = []
    for k, p in enumerate(sets):
        t, verdict, checks, per, cpu = timed_check(p)
        rows.append((t, verdict, checks, per, p, cpu))
        print(f"[{k + 1:3d}/{len(sets)}] {t:6.2f} s wall {cpu:6.2f} s cpu  {verdict:12s} "
              f"{describe(p)}", flush=True)
    times = np.array([r[0] for r in rows])
    cpus = np.array([r[5] for r in rows])
    print()
    print(f"check over {len(rows)} random sets (seed {args.seed}):")
    print(f"  wall: median {np.median(times):.2f} s   p95 {np.percentile(times, 95):.2f} s   "
          f"max {times.max():.2f} s   (goal: < 3 s, < 5 s, < 15 s)")
    print(f"  cpu:  median {np.median(cpus):.2f} s   p95 {np.percentile(cpus, 95):.2f} s   "
          f"max {cpus.max():.2f} s   (one thread: the wall time of an unloaded machine)")
    print(f"  load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end "
          f"({os.cpu_count()} cores): wall times above cpu times are waiting for a core")
    print(f"  baseline: check of the default set {base:.2f} s wall, {base_cpu:.2f} s cpu; "
          f"median / baseline = {np.median(times) / base:.2f} (wall), "
          f"{np.median(cpus) / base_cpu:.2f} (cpu)")
    print(f"  verdicts: {dict(collections.Counter(r[1] for r in rows))}")
    status = collections.Counter((c.name, c.status) for r in rows for c in r[2])
    inconclusive = {n: v for (n, s), v in status.items() if s == "inconclusive"}
    print(f"  inconclusive checks: {inconclusive}")
    print("  why formation / scalability checks were inconclusive:")
    for t, verdict, checks, per, p, cpu in rows:
        for c in checks:
            if c.status == "inconclusive" and c.name in ("formation.equilibrium",
                                                         "scalability.curve"):
                print(f"    {c.name}: {describe(p)}: {c.detail[:220]}")
    print("  five slowest:")
    for t, verdict, checks, per, p, cpu in sorted(rows, key=lambda r: -r[0])[:5]:
        parts = ", ".join(f"{k} {v:.2f}" for k, v in per.items() if v > 0.05)
        print(f"    {t:6.2f} s ({cpu:.2f} cpu) {verdict:12s} {describe(p)}  [{parts}]")
    if args.bfgs:
        bfgs_compare(sets, args.bfgs, args.seed)


if __name__ == "__main__":
    main()
