"""Simulator speed without any speed limit: robot-steps per second beside a numpy + cKDTree
baseline measured in the same run (issue 12).

Run: ``.venv/bin/python benchmarks/bench_simulate.py [--quick] [--threads T]``

Scenarios (RK4, dt = 0.01, exact feed-forward, ``v_max = inf``: a robot far from P_r moves at
gamma rho, about 2 units per step at the edge of a 1e4-robot swarm, so a neighbour search whose
cost grew with speed would show here):

- ``fig5``: the paper's Fig. 5 parameters (s_d = 2, k = gamma = 5, alpha1 = 0.5), N robots
  uniform on a square at the density of Fig. 5's start (20 robots on [-2, 2]^2, 1.25 per unit
  area), headings uniform, static reference at the centre. The swarm contracts toward the
  reference, so the sensed neighbours per robot grow during the run (printed: at the first and
  the last step); every N runs the same number of steps, hence the same physical time window,
  and the cost exponent p of time-per-step ~ N^p is fitted over N = 1e3 .. 1e5 on it;
- ``spread``: the Fig. 5 set spread over [-70, 70]^2 (the issue's N = 20000 start; also 1e4);
- ``short-range``: c_r = 12, l_r = 0.1, s_d = 1 on the Fig. 5 density square, 40 steps;
- ``h_stable``: ``reports/sources/h_stable.toml`` (s_d = 4) on the Fig. 5 density square.

Each row times whole ``simulate()`` calls (set-up, stepping and the final metrics; no files
written): ``--repeat`` runs (default 5) up to N = 2e4, one at N = 1e5, each followed by its own
baseline, so that both see the same phase of this virtual machine, whose speed drifts by tens
of per cent within minutes. The row shows the median run (by whole-run rate), the range of
the runs, the rate of the median run's stepping alone (``summary.json`` ``stepping_time_s``)
and per CPU-second of this process (other jobs on a shared machine take wall time, not CPU);
its ratio is the median of the runs' ratios.

Baseline ``numpy+cKDTree``: on the same run's states (ten frames spread over it, so at the
same growing neighbour counts), what a numpy simulator would pay for the forces alone: per RK4
stage a ``scipy.spatial.cKDTree.query_pairs(s_d)``, the pair force
f(d) = d (2 c_r / l_r e^{-r^2/l_r} - 2 c_a / l_a e^{-r^2/l_a}) of (eq. 7) vectorised in numpy
(checked here against the model's ``pair_force``) and the sums by ``np.bincount``; four per
step, nothing else (no Jacobian, no tracking law, no RK4 update), so it flatters the baseline.
The ratio compiled / baseline (whole run) is printed per row.

It also times the compiled RK4 step alone at the initial state (fixed state, no set-up, no
Python glue; best of 5), on 1 and 2 threads: the speed at the start density, apart from the
neighbour growth of the run and from the wall time other jobs take.

Goals (issue 12): >= 5e5 robot-steps/s at N = 1e4 for ``fig5`` and ``spread``; N = 1e5 runs to
the end in < 2 GiB (peak resident memory printed); p <= 1.1.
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
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from cno_analysis import params as params_mod  # noqa: E402
from cno_analysis.model import numeric as num  # noqa: E402
from cno_analysis.params import DEFAULT  # noqa: E402
from cno_analysis.simulate import simulate  # noqa: E402
from cno_analysis.simulate.initial import initial_state  # noqa: E402

DENSITY = 1.25
DT = 0.01
H_STABLE = Path(__file__).resolve().parents[1] / "reports" / "sources" / "h_stable.toml"


def _square(n: int) -> list[float]:
    half = 0.5 * math.sqrt(n / DENSITY)
    return [-half, half, -half, half]


def scenario(name: str, n: int, steps: int):
    """The Params of one benchmark scenario (see the module docstring)."""
    run = {"duration": steps * DT, "dt": DT, "seed": 0}
    if name == "fig5":
        return DEFAULT.replace(formation={"n_robots": n},
                               scenario={**run, "initial_region": _square(n)})
    if name == "spread":
        return DEFAULT.replace(formation={"n_robots": n},
                               scenario={**run, "initial_region": [-70.0, 70.0, -70.0, 70.0]})
    if name == "short-range":
        return DEFAULT.replace(potential={"c_r": 12.0, "l_r": 0.1, "sensing_distance": 1.0},
                               formation={"n_robots": n},
                               scenario={**run, "initial_region": _square(n)})
    if name == "h_stable":
        return params_mod.load(H_STABLE).replace(formation={"n_robots": n},
                                                 scenario={**run, "initial_region": _square(n)})
    raise ValueError(name)


def sensed_per_robot(P: np.ndarray, s_d: float) -> float:
    """Mean number of robots within s_d of a robot."""
    return 2.0 * cKDTree(P[:, :2]).query_pairs(s_d, output_type="ndarray").shape[0] / len(P)


def time_compiled(p, threads: int | None = None) -> dict:
    """One whole ``simulate()`` call: wall and CPU seconds, its timing split, neighbours."""
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(p, threads=threads)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert r.status == "ok", r.message
    s_d = p.potential.sensing_distance
    return {"wall": wall, "cpu": cpu, "stepping": r.summary["stepping_time_s"],
            "steps": r.summary["steps"], "n": p.formation.n_robots, "frames": r.state,
            "sensed0": sensed_per_robot(r.state[0], s_d),
            "sensed1": sensed_per_robot(r.state[-1], s_d)}


def _pair_force_numpy(d: np.ndarray, pot) -> np.ndarray:
    r2 = np.einsum("ij,ij->i", d, d)
    g = 2.0 * pot.c_r / pot.l_r * np.exp(-r2 / pot.l_r) \
        - 2.0 * pot.c_a / pot.l_a * np.exp(-r2 / pot.l_a)
    return d * g[:, None]


def check_baseline_formula(pot) -> None:
    """The baseline's numpy pair force equals the model's ``pair_force`` (so the baseline
    computes the same forces)."""
    d = np.random.default_rng(1).uniform(-1.5, 1.5, (64, 2))
    want, _J = num.pair_force_batch(d, pot)
    assert np.allclose(_pair_force_numpy(d, pot), want, rtol=1e-12, atol=1e-14)


def time_numpy_ckdtree(p, frames: np.ndarray, samples: int = 10) -> float:
    """Seconds per RK4 step of the baseline: four force evaluations at each of ``samples``
    frames spread over ``frames`` (T, N, 3), averaged."""
    pot = p.potential
    check_baseline_formula(pot)
    n = frames.shape[1]

    def forces(P):
        ij = cKDTree(P).query_pairs(pot.sensing_distance, output_type="ndarray")
        i, j = ij[:, 0], ij[:, 1]
        f = _pair_force_numpy(P[i] - P[j], pot)
        Fx = np.bincount(i, f[:, 0], n) - np.bincount(j, f[:, 0], n)
        Fy = np.bincount(i, f[:, 1], n) - np.bincount(j, f[:, 1], n)
        return np.column_stack([Fx, Fy])

    picks = np.unique(np.linspace(0, len(frames) - 1, samples).round().astype(int))
    states = [np.ascontiguousarray(frames[k, :, :2]) for k in picks]
    forces(states[0])  # warm up
    t0 = time.perf_counter()
    for P in states:
        for _stage in range(4):
            forces(P)
    return (time.perf_counter() - t0) / len(states)


def time_step_only(p, threads: int, reps: int = 5) -> tuple[float, float]:
    """(wall, CPU) seconds of one compiled RK4 step at the scenario's initial state, in the
    engine's Morton order; best of 5 rounds of ``reps`` steps."""
    from cno_analysis.simulate.backends import CompiledBackend, make_par
    from cno_analysis.simulate.ordering import spatial_order
    q = initial_state(p, np.random.default_rng(np.random.SeedSequence(p.scenario.seed).spawn(2)[0]))
    q = np.ascontiguousarray(q[spatial_order(q[:, :2], p.potential.sensing_distance, False)])
    n = q.shape[0]
    be = CompiledBackend(make_par(p), n, threads)
    so = np.zeros(n)
    rot = np.ascontiguousarray(np.column_stack([np.ones(n), np.zeros(n)]))
    ref3 = np.zeros((3, 4))
    be.rk4(q, DT, ref3, so, rot)
    wall = cpu = math.inf
    for _ in range(5):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(reps):
            be.rk4(q, DT, ref3, so, rot)
        wall = min(wall, (time.perf_counter() - t0) / reps)
        cpu = min(cpu, (time.process_time() - c0) / reps)
    return wall, cpu


ROWS = [  # (scenario, N, steps); --quick keeps N <= 1e4
    ("fig5", 1_000, 30), ("fig5", 10_000, 30), ("fig5", 100_000, 30),
    ("spread", 10_000, 30), ("spread", 20_000, 30),
    ("short-range", 10_000, 40),
    ("h_stable", 20_000, 10),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="N up to 1e4 only")
    ap.add_argument("--repeat", type=int, default=5,
                    help="whole runs per row up to N = 2e4, each beside its own baseline; the "
                         "row prints the median run and the range (default 5; N = 1e5: 1)")
    ap.add_argument("--threads", type=int, default=None,
                    help="OpenMP threads (default: the simulator's, 2 from N = 4096 "
                         "on an idle machine)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    simulate(scenario("fig5", 50, 2))  # compile / load the kernels first
    print(f"RK4, dt = {DT}, exact feed-forward, v_max = inf; load average at start "
          f"{load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} on {os.cpu_count()} cores")
    head = (f"{'scenario':>11} {'N':>7} {'steps':>5} {'sensed/robot':>13} {'s/step':>9} "
            f"{'robot-steps/s':>13} {'stepping r-s/s':>14} {'r-s per CPU-s':>13} "
            f"{'numpy+cKDTree':>13} {'ratio':>7}  {'runs: robot-steps/s min..max':>28}")
    print(head)
    results = {}
    for name, n, steps in ROWS:
        if args.quick and n > 10_000:
            continue
        p = scenario(name, n, steps)
        # the machine's speed drifts between runs: each run beside its own baseline, the row
        # the median run (by whole-run rate), the ratio the median of the runs' ratios
        runs = []
        for _ in range(max(1, args.repeat) if n <= 20_000 else 1):
            m = time_compiled(p, args.threads)
            m["base"] = time_numpy_ckdtree(p, m.pop("frames"))
            runs.append(m)
        rates = sorted(n * m["steps"] / m["wall"] for m in runs)
        m = sorted(runs, key=lambda r: r["wall"])[len(runs) // 2]
        m["ratio"] = float(np.median([r["base"] / (r["wall"] / r["steps"]) for r in runs]))
        results[name, n] = m
        per = m["wall"] / m["steps"]
        spread = f"{len(runs)}: {rates[0]:.3g}..{rates[-1]:.3g}" if len(runs) > 1 else "1"
        print(f"{name:>11} {n:>7} {steps:>5} {m['sensed0']:>6.1f}->{m['sensed1']:<6.1f} "
              f"{per:>9.4g} {n / per:>13.4g} {n * m['steps'] / m['stepping']:>14.4g} "
              f"{n * m['steps'] / m['cpu']:>13.4g} {n / m['base']:>13.4g} "
              f"{m['ratio']:>6.1f}x  {spread:>28}", flush=True)
    print("\nthe compiled RK4 step alone at the initial state (best of 5):")
    for name in ("fig5", "spread"):
        p = scenario(name, 10_000, 1)
        for thr in (1, 2):
            wall, cpu = time_step_only(p, thr)
            print(f"{name:>11} {10_000:>7} {thr} thread(s): {wall:.4g} s/step wall, "
                  f"{1e4 / wall:.3g} robot-steps/s; {1e4 / cpu:.3g} robot-steps per CPU-s",
                  flush=True)
    fit = [n for n in (1_000, 10_000, 100_000) if ("fig5", n) in results]
    if len(fit) >= 2:
        x = np.log([float(n) for n in fit])
        for key, what in (("wall", "whole run"), ("stepping", "stepping")):
            y = np.log([results["fig5", n][key] / results["fig5", n]["steps"] for n in fit])
            print(f"cost exponent p ({what}, fig5, time per step ~ N^p, N = {fit[0]:g} .. "
                  f"{fit[-1]:g}): {np.polyfit(x, y, 1)[0]:.3f}  (goal <= 1.1)")
    for name in ("fig5", "spread"):
        if (name, 10_000) in results:
            m = results[name, 10_000]
            print(f"robot-steps/s at N = 1e4, {name} (median run): "
                  f"{1e4 * m['steps'] / m['wall']:.3g} whole run, "
                  f"{1e4 * m['steps'] / m['stepping']:.3g} stepping  (goal >= 5e5); "
                  f"{m['ratio']:.1f}x its numpy + cKDTree baseline")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    load1 = os.getloadavg()
    print(f"peak resident memory: {peak:.0f} MiB (goal at N = 1e5: < 2048); load average at "
          f"end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
