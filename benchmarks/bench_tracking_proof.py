"""Benchmark: the interval-arithmetic proof of the tracking certificates (certify/verify.py)
against a floating-point sampling of the same conditions (no proof: a baseline of what a
"check on a grid" costs), in one run.

For the default gains (k = gamma = 5, W = 1), both feed-forward variants: the time to build
the certificate (envelope LP / SOS rate search), the time of the interval proof (number of
boxes), the time of a numpy evaluation of the same conditions on 20 001 angles, and the ratio.
Also the certified d against the exact worst case (exact feed-forward: the pass-through
envelope). Assumptions: warm imports (each timed step is run once before timing), one core.

Run: ``.venv/bin/python benchmarks/bench_tracking_proof.py``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from cno_analysis.certify.envelope import certify_envelope
from cno_analysis.certify.problem import TrackingProblem
from cno_analysis.certify.sos import certify_ultimate_bound
from cno_analysis.certify.verify import prove
from cno_analysis.tracking.bounds import passthrough_worst_case


def sampled_envelope(cert, k, g, n=20001):
    th = np.linspace(0.0, math.pi, n)
    psi = np.arccos(np.clip(th / math.pi, -1, 1))
    a = np.asarray(cert.chebyshev)
    N = len(a) - 1
    f = sum(a[m] * np.cos(2 * m * psi) for m in range(N + 1))
    b = [4 / math.pi * sum(m * a[m] for m in range(j + 1, N + 1)) for j in range(N)]
    fp = sum(b[j] * np.cos((2 * j + 1) * psi) for j in range(N))
    e1 = g * np.cos(th) ** 2 * f - k * th * fp - 1
    return min(e1.min(), f.min(), (cert.d_unit - f).min())


def sampled_rho_p(cert, k, g, n=20001):
    th = np.linspace(-math.pi, math.pi, n)
    s, c = np.sin(th), np.cos(th)
    p = sum(v * s ** i * c ** j for (i, j), v in cert.p)
    pt = sum(v * (i * s ** max(i - 1, 0) * c ** (j + 1) - j * s ** (i + 1) * c ** max(j - 1, 0))
             for (i, j), v in cert.p)
    F1, G1 = -g * c * c, -k * th + g * s * c
    c1 = -(p * F1 + pt * G1 + cert.rate * p)
    c2 = (cert.rate * cert.beta_unit) ** 2 - (p * p + pt * pt)
    return min(c1.min(), c2.min(), (p - 1).min())


def timed(fn, *args, repeat=3):
    fn(*args)
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    k = g = 5.0
    print(f"{'variant':8} {'build s':>8} {'proof s':>8} {'boxes':>6} {'sampled s':>10} "
          f"{'proof/sampled':>13} {'d':>9} {'exact worst':>11}")
    P = TrackingProblem(k, g, "exact", 1.0)
    tb, (cert, proof, _) = timed(certify_envelope, P, repeat=1)
    tp, proof = timed(prove, P, cert)
    ts, smin = timed(sampled_envelope, cert, k, g)
    worst = passthrough_worst_case(k, g)[0]
    print(f"{'exact':8} {tb:8.3f} {tp:8.3f} {sum(c.boxes for c in proof.covers):6d} {ts:10.4f} "
          f"{tp / ts:13.1f} {proof.d:9.5f} {worst:11.5f}")
    P = TrackingProblem(k, g, "none", 1.0)
    tb, res = timed(certify_ultimate_bound, P, repeat=1)
    tp, proof = timed(prove, P, res.certificate)
    ts, smin = timed(sampled_rho_p, res.certificate, k, g)
    print(f"{'none':8} {tb:8.3f} {tp:8.3f} {sum(c.boxes for c in proof.covers):6d} {ts:10.4f} "
          f"{tp / ts:13.1f} {proof.d:9.5f} {'-':>11}")


if __name__ == "__main__":
    main()
