"""Simulator speed: robot-steps per second, RK4 with the exact feed-forward (issue 3, "Speed").

Run: ``.venv/bin/python benchmarks/bench_simulate.py [--quick] [--threads2]``

Set-up (fixed density): N robots uniform on a square of area N / 1.25, the density of the
paper's Fig. 5 start (20 robots on [-2, 2]^2), headings uniform, the Fig. 5 parameters
(sensing_distance = 2, k = gamma = 5, alpha1 = 0.5), a static reference at the centre and
``v_max = 1`` (a robot speed limit: without it the robots far from the centre start at
gamma * rho ~ 100 units/s and the run measures the neighbour-list rebuilds of that transient,
not the steady cost). dt = 0.01. Each row times whole ``simulate()`` calls, set-up included.

Baselines, measured in the same run (at the small N only, few steps):
- ``python-loop``: a plain per-robot Python loop: for each robot, a loop over its neighbours
  calling the model's ``pair_force`` Function, then the per-robot kernels, RK4 in numpy;
- ``all-pairs-numpy``: numpy over all N(N-1)/2 pairs with the CasADi Functions mapped over the
  pairs and robots (the simulator's ``backend="casadi"`` with an all-pairs list).

Prints a table (whole-run and marginal cost per step, see ``time_compiled``), the speed-up
ratios against the baselines at equal N, and the cost exponent
p of time-per-step ~ N^p fitted from N = 1e3 to 1e5 (goal: >= 5e5 robot-steps/s at N = 1e4
and p <= 1.15).
"""

from __future__ import annotations

import os

# numpy's BLAS threads spin after each call and would be charged to this process's CPU time;
# the simulator's numpy glue does not need them.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from cno_analysis.params import DEFAULT  # noqa: E402
from cno_analysis.simulate import kernels, simulate  # noqa: E402
from cno_analysis.simulate.backends import CasadiBackend, make_par  # noqa: E402
from cno_analysis.simulate.neighbours import NeighbourList  # noqa: E402

DENSITY = 1.25
DT = 0.01


def scenario(n: int, steps: int):
    half = 0.5 * math.sqrt(n / DENSITY)
    return DEFAULT.replace(formation={"n_robots": n}, tracking={"v_max": 1.0},
                           scenario={"duration": steps * DT, "dt": DT, "seed": 0,
                                     "initial_region": [-half, half, -half, half]})


CPU = {}


def _run(n: int, steps: int, threads: int) -> float:
    p = scenario(n, steps)
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(p, progress=False, threads=threads)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert r.status == "ok", r.message
    CPU[n, steps, threads] = cpu
    return wall


def time_compiled(n: int, steps: int, threads: int = 1) -> tuple[float, float]:
    """(whole-run seconds per step, marginal seconds per step).

    The whole-run figure divides one ``simulate()`` call of ``steps`` steps, set-up and final
    metrics included, by ``steps``; the marginal one is (T(2 steps) - T(steps)) / steps, the
    cost of one more step with the set-up removed (neighbour-list rebuilds stay in)."""
    t1 = _run(n, steps, threads)
    t2 = _run(n, 2 * steps, threads)
    return t1 / steps, max(t2 - t1, 1e-12) / steps


def time_step_only(n: int, reps: int, threads: int = 1) -> tuple[float, float]:
    """(wall, CPU) seconds of one compiled RK4 step on the fixed initial state (Morton order,
    neighbour list built once): the C step alone, without set-up and Python glue; best of 5
    rounds of ``reps`` steps."""
    from cno_analysis.simulate.backends import CompiledBackend
    from cno_analysis.simulate.engine import spatial_order
    p, q = _initial(n)
    q = np.ascontiguousarray(q[spatial_order(q[:, :2], p.potential.sensing_distance, False)])
    be = CompiledBackend(make_par(p), n, threads)
    nl = NeighbourList(n, p.potential.sensing_distance)
    nl.build(q)
    so = np.zeros(n)
    rot = np.column_stack([np.ones(n), np.zeros(n)])
    ref3 = np.zeros((3, 4))
    be.rk4(q, DT, ref3, so, rot, nl)
    wall = cpu = math.inf
    for _ in range(5):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(reps):
            code = be.rk4(q, DT, ref3, so, rot, nl)[0]
            assert code == 0
        wall = min(wall, (time.perf_counter() - t0) / reps)
        cpu = min(cpu, (time.process_time() - c0) / reps)
    return wall, cpu


def _initial(n):
    from cno_analysis.simulate.engine import initial_state
    p = scenario(n, 1)
    return p, initial_state(p, np.random.default_rng(np.random.SeedSequence(0).spawn(2)[0]))


def time_python_loop(n: int, steps: int) -> float:
    """Per-robot Python loop over a neighbour list, calling the CasADi Functions one by one."""
    p, q = _initial(n)
    par = make_par(p)
    nl = NeighbourList(n, p.potential.sensing_distance)
    nl.build(q)
    nbrs = [[] for _ in range(n)]
    for a, b in zip(nl.pi, nl.pj):
        nbrs[a].append(b)
        nbrs[b].append(a)
    pf, sa, sc = kernels.pair_force(), kernels.stage_a(), kernels.stage_c()
    theta, sd2 = par[:4], par[4]
    rot = [1.0, 0.0]

    def rhs(q):
        F = np.zeros((n, 2))
        J = {}
        for i in range(n):
            for j in nbrs[i]:
                d = q[i, :2] - q[j, :2]
                if d @ d < sd2:
                    f, jac = pf(d, theta)
                    F[i] += np.asarray(f).ravel()
                    J[i, j] = np.asarray(jac)
        Pdot = np.zeros((n, 2))
        for i in range(n):
            Pdot[i] = np.asarray(sa(q[i], [0, 0], F[i], 0, rot, 0, par[5:7], par[7:9],
                                    par[10])[2]).ravel()
        out = np.zeros((n, 3))
        for i in range(n):
            dF = np.zeros(2)
            for j in nbrs[i]:
                if (i, j) in J:
                    dF += J[i, j] @ (Pdot[i] - Pdot[j])
            out[i] = np.asarray(sc(q[i], [0, 0], [0, 0], F[i], dF, 0, rot, 0, par[5:7],
                                   par[7:9], par[9], par[10], par[11], Pdot[i])[0]).ravel()
        return out

    t0 = time.perf_counter()
    for _ in range(steps):
        k1 = rhs(q)
        k2 = rhs(q + 0.5 * DT * k1)
        k3 = rhs(q + 0.5 * DT * k2)
        k4 = rhs(q + DT * k3)
        q = q + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return (time.perf_counter() - t0) / steps


def time_all_pairs_numpy(n: int, steps: int) -> float:
    p, q = _initial(n)
    be = CasadiBackend(make_par(p), n)
    nl = NeighbourList(n, math.inf)
    nl.build(q)
    so = np.zeros(n)
    rot = np.column_stack([np.ones(n), np.zeros(n)])
    ref3 = np.zeros((3, 4))
    t0 = time.perf_counter()
    for _ in range(steps):
        code, q, *_ = be.rk4(q, DT, ref3, so, rot, nl)
    return (time.perf_counter() - t0) / steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="N up to 1e4 only")
    ap.add_argument("--threads2", action="store_true", help="also time 2 OpenMP threads")
    args = ap.parse_args(argv)
    sizes = [100, 1000, 10_000] + ([] if args.quick else [100_000])
    steps = {100: 400, 1000: 100, 10_000: 30, 100_000: 10}
    time_compiled(100, 5)  # compile / load the kernels outside the timings
    rows = {}
    print(f"density {DENSITY} robots/unit^2, dt = {DT}, RK4, exact feed-forward, v_max = 1")
    print(f"{'N':>8} {'method':>16} {'steps':>6} {'s/step':>11} {'robot-steps/s':>14}"
          f" {'marginal s/step':>16} {'marginal r-s/s':>15} {'r-s per CPU-s':>14}")
    for n in sizes:
        for name, thr in (("compiled", 1), ("compiled-2thr", 2)):
            if thr == 2 and not (args.threads2 and n >= 10_000):
                continue
            per, marginal = time_compiled(n, steps[n], threads=thr)
            rows[n, name] = per
            rows[n, name + "-marginal"] = marginal
            cpu_rate = n * steps[n] / CPU[n, steps[n], thr]
            print(f"{n:>8} {name:>16} {steps[n]:>6} {per:>11.4g} {n / per:>14.4g}"
                  f" {marginal:>16.4g} {n / marginal:>15.4g} {cpu_rate:>14.4g}", flush=True)
    print("\nthe compiled RK4 step alone (fixed state, no set-up or Python glue; best of 5):")
    for n in [n for n in (10_000, 100_000) if n in sizes]:
        for thr in (1, 2) if args.threads2 else (1,):
            wall, cpu = time_step_only(n, max(2, 200_000 // n), thr)
            print(f"{n:>8} {'step-only-' + str(thr) + 'thr':>16} {wall:>11.4g} s/step wall"
                  f" {n / wall:>11.4g} r-s/s   {cpu:>9.4g} s/step CPU {n / cpu:>11.4g} r-s per"
                  " CPU-s", flush=True)
    for n, k in ((100, 2), (1000, 1)):
        for name, fn in (("python-loop", time_python_loop),
                         ("all-pairs-numpy", time_all_pairs_numpy)):
            per = fn(n, k)
            rows[n, name] = per
            print(f"{n:>8} {name:>16} {k:>6} {per:>11.4g} {n / per:>14.4g}", flush=True)
    print("\nspeed-up of compiled at equal N:")
    for n in (100, 1000):
        for name in ("python-loop", "all-pairs-numpy"):
            print(f"  N = {n:>5}: {rows[n, name] / rows[n, 'compiled']:9.1f} x {name}")
    fit = [n for n in (1000, 10_000, 100_000) if (n, "compiled") in rows]
    if len(fit) >= 2:
        x = np.log([float(n) for n in fit])
        for key, what in (("compiled", "whole run"), ("compiled-marginal", "marginal")):
            y = np.log([rows[n, key] for n in fit])
            slope = np.polyfit(x, y, 1)[0]
            print(f"\ncost exponent p ({what}, time per step ~ N^p, N = {fit[0]:g} .. "
                  f"{fit[-1]:g}): {slope:.3f}  (goal <= 1.15)", end="")
        print()
    print("(r-s per CPU-s: robot-steps per second of this process's CPU time, whole run; on a "
          "machine shared with other jobs it is closer to what an idle core gives)")
    if (10_000, "compiled") in rows:
        print(f"robot-steps/s at N = 1e4: {10_000 / rows[10_000, 'compiled']:.3g} whole run, "
              f"{10_000 / rows[10_000, 'compiled-marginal']:.3g} marginal  (goal >= 5e5)")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory: {peak:.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
