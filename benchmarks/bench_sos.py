"""Benchmark: the no-feed-forward SOS program of the ultimate bound (cno_analysis.certify.sos,
``proofs/tracking.md`` s. 6) solved by the toolkit against Drake on the same program.

The program is (C1)-(C3) at one fixed rate lam (the rate ``certify_ultimate_bound`` settles on)
for the default gains k = gamma = 5, W = 1, p of degree 4. Three ways to build and solve it:

- ours (default): ``sos._build_program`` assembles the coefficient-matching system in
  numpy/scipy and hands the conic program to ``clarabel.DefaultSolver`` directly;
- ours via cvxpy: the same equality system as a cvxpy problem, Clarabel underneath (the
  cross-check path, ``backend="cvxpy"``);
- Drake: pydrake ``MathematicalProgram``; p, beta and the multipliers as Drake decision
  variables, the targets of (C1)-(C3) computed in Drake's symbolic algebra from the same
  dynamics F, G, the same Gram bases (``NewSosPolynomial``) and free multipliers, one
  ``AddEqualityConstraintBetweenPolynomials`` per identity, solved with ``ClarabelSolver``.
  The monomial bases are handed to Drake ready-made (taken from our program), so Drake's
  construction time excludes choosing them; ours includes it (conservative for our side).

Construction and solve are timed where they really split: "build" is everything before the
data reach the solver (our Python assembly / Drake's program construction), "prepare" the
translation into the solver's format (cvxpy's canonicalisation; stacking the Clarabel data;
for Drake it happens inside ``Solve``), "solve" the solver call. Every timing is the best and
the median of ``--repeat`` runs (interleaved, so load on the shared machine hits all alike).
Prints both programs' sizes (equality rows, Gram blocks) and optima, and the ratios
Drake / ours and cvxpy / ours; the goal of issue 10 is ours <= Drake. Also times the whole
rate search (6 solves, no proof) with each backend.

Run: ``.venv/bin/python benchmarks/bench_sos.py [--repeat N]``. Drake is benchmark-only
(``pip install drake``, the ``bench`` extra); without it the Drake rows are skipped, said so.

Measured 2026-12-17 on the 2 shared cores (load average 6-9, drake 1.51.1, clarabel 0.11.1),
best / median total per program: ours 13.0 / 30.1 ms, Drake 18.8 / 52.3 ms (ratio Drake / ours
1.44x / 1.74x), cvxpy path 45.1 / 127.7 ms (3.5x / 4.2x; its canonicalisation alone 33 ms);
a second run at higher load: ours 33.9 / 46.0, Drake 51.6 / 59.8 (1.52x / 1.30x). All three
programs: 126 equality rows, 62 free scalars, Gram blocks 8, 8, 8, 7, 5, 5, 5, 4, 4, 4, 3, 3,
2, 2 (Drake passes the two 2x2 blocks to Clarabel as second-order cones), 10 Clarabel
iterations, beta 0.67650315 (Drake - ours 1.0e-8, cvxpy - ours 3.3e-9). Our time is about
3 ms of Python construction and the Clarabel call; Drake's construction ~5 ms in C++ and its
Clarabel call slower on the same data. Rate search (6 solves): 0.23 s vs 0.47 s with cvxpy.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from cno_analysis.certify import sos
from cno_analysis.certify.problem import TrackingProblem
from cno_analysis.model.polar import polar_polynomial_data, split_rho


def ours(data, W, rate, backend):
    t0 = time.perf_counter()
    built = sos._build_program(data.F, data.G, W, rate, p_degree=4)
    sol = built.program.solve(built.objective, backend=backend)
    total = time.perf_counter() - t0
    return {"total": total, "build": sol.build_time, "prepare": sol.prepare_time,
            "solve": sol.solve_time, "beta": sol.values.get(built.beta), "status": sol.status,
            "rows": sol.n_equalities, "grams": sorted(sol.gram_sizes, reverse=True),
            "n_free": built.program.n_free}


def drake(data, W, rate, built):
    """The same program in pydrake; ``built`` supplies only the monomial bases and factors."""
    from pydrake.solvers import ClarabelSolver, MathematicalProgram
    from pydrake.symbolic import Expression, Monomial, Polynomial

    t0 = time.perf_counter()
    prog = MathematicalProgram()
    x = prog.NewIndeterminates(5, "x")          # s, c, t, u_par, u_perp (sos.VARS)

    def mono(e):
        return Monomial({x[i]: int(k) for i, k in enumerate(e) if k})

    def num(poly):
        return Polynomial({mono(m): Expression(c) for m, c in poly.items()})

    def free(basis):
        v = prog.NewContinuousVariables(len(basis), "mu")
        return Polynomial({mono(m): Expression(vi) for m, vi in zip(basis, v)}), v

    F1, F0 = (num(q) for q in split_rho(data.F))
    G1, G0 = (num(q) for q in split_rho(data.G))
    p, p_vars = free(built.p_basis)
    beta = prog.NewContinuousVariables(1, "beta")[0]
    s, c = x[0], x[1]
    p_th = Polynomial(c) * p.Differentiate(s) - Polynomial(s) * p.Differentiate(c)
    eps = built.margins
    one = Polynomial(1.0)
    targets = {
        "C1_rate": -(p * F1 + p_th * G1 + rate * p) - eps["C1_rate"] * one,
        "C2_input": Polynomial({Monomial(): rate * beta - eps["C2_input"]})
                    - (p * F0 + p_th * G0),
        "C3_positive": p - (1.0 + eps["C3_positive"]) * one,
    }
    grams = []
    for ident in built.program.identities:
        rhs = Polynomial(0.0)
        for term in ident.terms:
            if term.kind == "sos":
                sigma, Q = prog.NewSosPolynomial(np.array([mono(m) for m in term.basis]))
                grams.append(Q.shape[0])
                rhs += sigma * num(term.factor)
            else:
                mu, _ = free(term.basis)
                rhs += mu * num(term.factor)
        prog.AddEqualityConstraintBetweenPolynomials(targets[ident.name], rhs)
    prog.AddLinearCost(beta)
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    result = ClarabelSolver().Solve(prog)
    solve = time.perf_counter() - t1
    rows = sum(b.evaluator().num_constraints() for b in prog.linear_equality_constraints())
    return {"total": time.perf_counter() - t0, "build": build, "prepare": float("nan"),
            "solve": solve, "clarabel": result.get_solver_details().solve_time,
            "beta": result.GetSolution(beta) if result.is_success() else None,
            "status": str(result.get_solution_result()), "rows": rows,
            "grams": sorted(grams, reverse=True), "n_free": prog.num_vars() - sum(
                m * (m + 1) // 2 for m in grams)}


def have_drake() -> bool:
    try:
        from pydrake.solvers import ClarabelSolver
    except ImportError:
        return False
    return ClarabelSolver().available() and ClarabelSolver().enabled()


def summary(runs: list, key: str) -> tuple[float, float]:
    vals = [r[key] for r in runs]
    return min(vals), statistics.median(vals)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args(argv)
    W = 1.0
    problem = TrackingProblem(5.0, 5.0, "none", W)
    data = polar_polynomial_data(5.0, 5.0, 0.0)
    res = sos.certify_ultimate_bound(problem, prove_it=False)
    rate = res.proposal.rate
    built = sos._build_program(data.F, data.G, W, rate, p_degree=4)
    with_drake = have_drake()
    if not with_drake:
        print("pydrake is NOT installed (pip install drake): Drake rows skipped")
    methods = {"ours (Clarabel direct)": lambda: ours(data, W, rate, "clarabel"),
               "ours via cvxpy": lambda: ours(data, W, rate, "cvxpy")}
    if with_drake:
        methods["Drake (ClarabelSolver)"] = lambda: drake(data, W, rate, built)
    for f in methods.values():      # warm-up: imports, first Clarabel call
        f()
    runs = {name: [] for name in methods}
    for _ in range(args.repeat):
        for name, f in methods.items():
            runs[name].append(f())
    print(f"no-feed-forward SOS program, k = gamma = 5, W = 1, p degree 4, rate lam = {rate:.6g}"
          f" (best / median of {args.repeat} runs, ms)")
    for name, rs in runs.items():
        r = rs[-1]
        print(f"\n  {name}: status {r['status']}, beta = {r['beta']!r}")
        print(f"    size: {r['rows']} equality rows, {r['n_free']} free scalars, "
              f"{len(r['grams'])} Gram blocks {r['grams']}")
        parts = ["build", "prepare", "solve", "total"] + (["clarabel"] if "clarabel" in r else [])
        print("    " + ", ".join(
            "{} {:.2f} / {:.2f}".format(k, *(1e3 * v for v in summary(rs, k))) for k in parts))
    ref = runs["ours (Clarabel direct)"]
    base_best, base_med = summary(ref, "total")
    print()
    for name, rs in runs.items():
        if rs is ref:
            continue
        best, med = summary(rs, "total")
        dbeta = abs(rs[-1]["beta"] - ref[-1]["beta"]) if rs[-1]["beta"] is not None else None
        print(f"  ratio {name} / ours (total): best {best / base_best:.2f}x, median "
              f"{med / base_med:.2f}x; |beta - ours| = {dbeta!r}")
    print("\nwhole rate search (6 solves, no proof), best of 3:")
    timings = {}
    for backend in ("clarabel", "cvxpy"):
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            r = sos.certify_ultimate_bound(problem, prove_it=False, backend=backend)
            # the polynomial fit of the dynamics (model/polar.py) is the same for both
            ts.append(time.perf_counter() - t0 - r.timings["fit"])
        timings[backend] = min(ts)
        print(f"  {backend:8s}: {min(ts):.3f} s without the fit of the dynamics "
              f"({r.timings['fit']:.3f} s), beta {r.proposal.beta!r}")
    print(f"  ratio cvxpy / clarabel: {timings['cvxpy'] / timings['clarabel']:.2f}x")


if __name__ == "__main__":
    main()
