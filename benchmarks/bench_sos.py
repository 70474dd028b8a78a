"""Benchmark: the SOS ultimate-bound certificate (cno_analysis.certify.sos) against a generic SOS
front end building the same program.

The program is (C1)-(C3) of ``proofs/tracking.md`` s. 6 at one fixed rate lam (the rate the
search in ``certify_ultimate_bound`` settles on), with the same multipliers and degrees:

- ours: sparse coefficient matching in numpy/scipy, one cvxpy problem, Clarabel;
- generic: SumOfSquares (PyPI ``SumOfSquares``, on PICOS and sympy), CVXOPT (the SDP solver
  PICOS finds here). It chooses its own Gram bases (all monomials up to half the degree), so
  its program is at least as large as ours.

Prints, for each feed-forward variant, the construction and solve times of both, their ratio,
and both optimal beta (= certified d before validation). Also times the whole certificate
(rate search + solver-free validation), which the issue requires under 2 s, with the rate search
solving one compiled :class:`AffineSOSFamily` against canonicalising a program per rate.

Run: ``.venv/bin/python benchmarks/bench_sos.py [--quick]``. Without SumOfSquares installed it
says so and prints only our timings (install: ``.venv/bin/pip install SumOfSquares``). The generic
front end needs ~10 min (CVXOPT) for the no-feed-forward program on this machine; ``--quick``
skips that one case. Measured 2026-12-14 (2 shared cores): exact ff ours 0.030 s vs generic
1.12 s (38x); no ff ours 0.25 s vs generic 566 s (2256x); both give the same beta.
"""

from __future__ import annotations

import math
import time

from cno_analysis.certify import sos
from cno_analysis.tracking.error_dynamics import polar_polynomial_data


def ours(data, W, rate, ff):
    kw = dict(p_degree=0, c_min=math.cos(0.1)) if ff else dict(p_degree=4, c_min=-1.0)
    t0 = time.perf_counter()
    cert = sos.solve_ultimate_bound(data.F, data.G, W, rate, feedforward=ff, **kw)
    return time.perf_counter() - t0, cert.timings["build"], cert.beta, cert.solver_status


def generic(data, W, rate, ff):
    import picos  # noqa: F401  (SumOfSquares needs it)
    import sympy as sp
    from SumOfSquares import SOSProblem, poly_variable

    t0 = time.perf_counter()
    s, c, t, a, b = sp.symbols("s c t a b")
    names = (s, c, t, a, b)

    def to_sym(poly6):
        return sum(coef * sp.Mul(*[v ** e for v, e in zip((sp.Symbol("rho"),) + names, m)])
                   for m, coef in poly6.items())

    rho = sp.Symbol("rho")
    F = sp.expand(to_sym(data.F))
    G = sp.expand(to_sym(data.G))
    F1, F0 = F.coeff(rho, 1), F.coeff(rho, 0)
    G1, G0 = G.coeff(rho, 1), G.coeff(rho, 0)
    p_deg = 0 if ff else 4
    half = p_deg // 2
    prob = SOSProblem()
    p = poly_variable("p", [s, c], p_deg) if p_deg else sp.Symbol("p_0")
    beta = sp.Symbol("beta")
    pth = c * sp.diff(p, s) - s * sp.diff(p, c)
    h = s ** 2 + c ** 2 - 1
    eps1, eps2, eps3 = sos.MARGIN * rate, sos.MARGIN * rate * max(W, 1e-6), sos.MARGIN
    c0 = math.cos(0.1)
    region = ff

    def sos_mult(name, vars_, deg):
        if deg == 0:
            q = sp.Symbol(f"{name}_0")
            prob.add_constraint(prob.sym_to_var(q) >= 0)
            return q
        q = poly_variable(name, vars_, deg)
        prob.add_sos_constraint(q, vars_)
        return q

    deg1 = max(p_deg + 2, 2)
    top1 = 2 * ((deg1 + 1) // 2)
    expr1 = -(p * F1 + pth * G1 + rate * p) - eps1
    tcons = [t * s - s ** 2, t ** 2 - 2 + 2 * c, math.pi ** 2 / 2 * (1 - c) - t ** 2]
    for i, g in enumerate(tcons):
        expr1 -= sos_mult(f"tau1_{i}", [s, c, t], 2 * max((deg1 - 2) // 2, 0)) * g
    expr1 -= poly_variable("mu1", [s, c, t], top1 - 2) * h
    if region:
        expr1 -= sos_mult("tau1c", [s, c, t], 2 * max((deg1 - 1) // 2, 0)) * (c - c0)
    prob.add_sos_constraint(sp.expand(expr1), [s, c, t])
    expr2 = rate * beta - (p * F0 + pth * G0) - eps2
    expr2 -= sos_mult("tau2", [s, c], 2 * half) * (W * W - a ** 2 - b ** 2)
    expr2 -= poly_variable("mu2", [s, c, a, b], 2 * half + 2) * h
    if region:
        expr2 -= sos_mult("tau2c", [s, c, a, b], 2) * (c - c0)
    prob.add_sos_constraint(sp.expand(expr2), [s, c, a, b])
    expr3 = p - 1 - eps3
    if p_deg:
        expr3 -= poly_variable("mu3", [s, c], max(p_deg - 2, 0)) * h
        prob.add_sos_constraint(sp.expand(expr3), [s, c])
    else:
        prob.add_constraint(prob.sym_to_var(p) >= 1 + eps3)
    prob.set_objective("min", prob.sym_to_var(beta))
    build = time.perf_counter() - t0
    status = "unknown"
    try:
        sol = prob.solve(solver="cvxopt")
        status = sol.claimedStatus
        b_val = float(prob.sym_to_var(beta).value)
    except Exception as exc:  # noqa: BLE001 - report, do not hide
        status, b_val = f"error: {exc}", float("nan")
    return time.perf_counter() - t0, build, b_val, status


def main(argv=None):
    import sys

    quick = "--quick" in (sys.argv[1:] if argv is None else argv)
    W, k, g = 1.0, 5.0, 5.0
    try:
        import SumOfSquares  # noqa: F401
        have_generic = True
    except ImportError:
        have_generic = False
        print("SumOfSquares is NOT installed: generic front-end timings are skipped "
              "(.venv/bin/pip install SumOfSquares)")
    for ff in (1.0, 0.0):
        data = polar_polynomial_data(k, g, ff)
        sos.certify_ultimate_bound(data.F, data.G, W, k, g, feedforward=ff)  # warm-up
        t0 = time.perf_counter()
        cert = sos.certify_ultimate_bound(data.F, data.G, W, k, g, feedforward=ff)
        whole = time.perf_counter() - t0
        t0 = time.perf_counter()
        fresh = sos.certify_ultimate_bound(data.F, data.G, W, k, g, feedforward=ff,
                                           compile_once=False)
        whole_fresh = time.perf_counter() - t0
        label = "exact feed-forward" if ff else "no feed-forward"
        print(f"\n[{label}] certificate: status {cert.status}, d = {cert.d:.6g}, "
              f"rate {cert.rate:.4g}; whole certificate (search of {cert.timings['n_solves']} "
              f"solves + validation) {whole:.3f} s (budget 2 s)")
        print(f"  rate search, one program canonicalised per rate (baseline): {whole_fresh:.3f} s,"
              f" d = {fresh.d:.6g}; ratio baseline / compiled family {whole_fresh / whole:.1f}x")
        t_ours, b_ours, beta_ours, st_ours = min(
            (ours(data, W, cert.rate, ff) for _ in range(3)), key=lambda r: r[0])
        print(f"  ours    : build {b_ours:.4f} s, build+solve {t_ours:.4f} s, beta "
              f"{beta_ours:.6g} ({st_ours})")
        if have_generic and quick and not ff:
            print("  generic : skipped (--quick; takes ~10 min)")
        elif have_generic:
            t_gen, b_gen, beta_gen, st_gen = generic(data, W, cert.rate, ff)
            print(f"  generic : build {b_gen:.4f} s, build+solve {t_gen:.4f} s, beta "
                  f"{beta_gen:.6g} ({st_gen})")
            print(f"  ratio generic / ours (build+solve): {t_gen / t_ours:.1f}x")


if __name__ == "__main__":
    main()
