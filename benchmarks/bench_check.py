"""Speed of the pairwise part of ``check`` (issue 2): warm in-process and cold CLI.

Baselines measured in the same run:
- warm: a plain numpy + scipy.brentq computation of r* and the radial curvature (what a user
  would write by hand, with none of the toolkit's cross-checks);
- cold: ``python -c "import numpy, casadi"``, the unavoidable import cost.
Also times a cold check of a tracking parameter set the proposal store has never seen.

Run: ``python benchmarks/bench_check.py``. Goal (issue 2): warm pairwise part < 50 ms, cold
``cno-analysis check`` < 2 s.
"""

from __future__ import annotations

import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np
from scipy.optimize import brentq

from cno_analysis.check import audit_section, pair_section
from cno_analysis.params import DEFAULT


def pairwise_part(params):
    return (audit_section.section(params), pair_section.pair_section(params),
            pair_section.theorem1_section(params))


def baseline(params):
    p = params.potential
    g = lambda r: (-2 * p.c_r / p.l_r * np.exp(-r * r / p.l_r) + 2 * p.c_a / p.l_a * np.exp(-r * r / p.l_a))  # noqa: E731
    r = np.geomspace(1e-6, math.sqrt(700 * max(p.l_a, p.l_r)), 4000)
    v = g(r)
    i = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0][0]
    return brentq(g, r[i], r[i + 1])


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def main():
    pairwise_part(DEFAULT)  # warm the CasADi Function caches
    ours, ours_med = best_of(lambda: pairwise_part(DEFAULT), 20)
    base, base_med = best_of(lambda: baseline(DEFAULT), 20)
    print(f"warm pairwise part of check: best {ours * 1e3:.1f} ms, median {ours_med * 1e3:.1f} ms "
          f"(goal < 50 ms)")
    print(f"  hand-written numpy/brentq baseline: best {base * 1e3:.2f} ms; ratio ours/baseline "
          f"= {ours / base:.1f}")
    cmd = [sys.executable, "-m", "cno_analysis", "check", "--json"]
    cold, cold_med = best_of(lambda: subprocess.run(cmd, capture_output=True, check=False), 5)
    imp, _ = best_of(lambda: subprocess.run([sys.executable, "-c", "import numpy, casadi"],
                                            capture_output=True, check=True), 5)
    print(f"cold `cno-analysis check --json` (all sections present): best {cold:.2f} s, median "
          f"{cold_med:.2f} s (goal < 2 s)")
    print(f"  import numpy+casadi baseline: {imp:.2f} s; ratio {cold / imp:.1f}")
    # a tracking parameter set never seen before: the proposal store misses, so the check
    # imports cvxpy and solves the SOS and LMI programs (then stores them for the next run)
    import random
    import tempfile

    times = []
    for _ in range(3):
        k = round(random.uniform(2.0, 9.0), 6)
        with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as fh:
            fh.write(f"[tracking]\nk = {k}\n")
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cno_analysis", "check", fh.name, "--json"],
                       capture_output=True, check=False)
        times.append(time.perf_counter() - t0)
        os.unlink(fh.name)
    print(f"cold check of a never-seen tracking set (solves SOS/LMI, imports cvxpy): best "
          f"{min(times):.2f} s, median {statistics.median(times):.2f} s")


if __name__ == "__main__":
    main()
