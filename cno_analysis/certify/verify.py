"""The checker: proves a tracking certificate for the problem being checked, in interval
arithmetic, from the certificate's numbers and the CasADi model alone.

This module imports no solver and none of the modules that produce certificates
(:mod:`~cno_analysis.certify.sos`, :mod:`~cno_analysis.certify.envelope`): they use it, never
the reverse. What it proves (derivations in ``proofs/tracking.md`` s. 2 and 6):

The error dynamics of (eq. 3-4) are rho' = rho F1 + F0 and rho dphi' = rho G1 + G0 with
F1, G1 polynomials in (s, c, t) = (sin dphi, cos dphi, dphi) and F0 = u_par, G0 = u_perp (no
feed-forward) or G0 = 0 (exact feed-forward), taken from :func:`~cno_analysis.model.polar.
polar_polynomial_data` for the problem's own k, gamma and variant. All bounds are for W = 1
and scale linearly with W (the dynamics are invariant under rho -> lam rho, u -> lam u).

- **Envelope** (:class:`EnvelopeCertificate`, exact feed-forward, G0 = 0): f(dphi) =
  sum_n a_n T_2n(dphi / pi) even in dphi. If on [-pi, pi]
  (E1) -(F1 f - G1 f') - 1 > 0, (E2) f > 0, (E3) d_unit - f > 0,
  then V = rho / f satisfies V' <= (1 - V) W / f, so V <= 1 + (V(0) - 1)^+ e^{-W t / d}
  and lim sup rho <= W d_unit for every target with |u| <= W, including targets that reach the
  robot and pass through it (V = 0 at rho = 0 whatever dphi jumps to).
- **rho p** (:class:`RhoPCertificate`, either variant): p(s, c) a polynomial. If on [-pi, pi]
  (C1) -(p F1 + p' G1 + lam p) > 0, (C2) (lam beta)^2 - sup_{|u|<=1}(p F0 + p' G0)^2 > 0,
  (C3) p - 1 > 0 (p' = dp/d dphi = c p_s - s p_c), then V = rho p satisfies
  V' <= -lam (V - W beta) for rho > 0, and lim sup rho <= W beta; V is continuous through
  rho = 0 and through the wrap dphi = +-pi (checked at t = pi and t = -pi, and V' is affine in
  t, so the Filippov convex combinations are covered too).

The conditions are evaluated with outward-rounded ``arb`` balls on a cover of the whole heading
range (:func:`~cno_analysis.certify.interval.prove_positive`); a pass is a theorem about real
numbers. No multipliers or Gram matrices enter: the cover is the proof.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from flint import arb

from ..model.polar import polar_polynomial_data, split_rho
from ..status import INCONCLUSIVE, PASS
from .interval import prove_positive as _prove_positive
from .problem import TrackingProblem

__all__ = ["EnvelopeCertificate", "RhoPCertificate", "TrackingProof", "prove", "scale_bound",
           "certificate_from_json"]

_HALF_PI_UP = math.nextafter(math.pi / 2, 2.0)   # > pi/2: the cover contains [0, pi/2]
_PI_UP = math.nextafter(math.pi, 4.0)            # > pi


def _finite_float(name, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"certificate field `{name}` must be a finite number, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class EnvelopeCertificate:
    """f(dphi) = sum_n chebyshev[n] T_2n(dphi / pi) and the claimed unit bound d_unit
    (module docstring). ``k``, ``gamma``, ``feedforward`` record the problem it was built
    for; the proof uses the checked problem's, and a mismatch is refused."""

    k: float
    gamma: float
    feedforward: str
    chebyshev: tuple
    d_unit: float
    kind: str = "envelope"

    def to_json(self) -> dict:
        return {"kind": self.kind, "k": self.k, "gamma": self.gamma,
                "feedforward": self.feedforward, "chebyshev": list(self.chebyshev),
                "d_unit": self.d_unit}


@dataclass(frozen=True)
class RhoPCertificate:
    """V = rho p(s, c) with ``p`` = ((s exponent, c exponent), coefficient) pairs, decay
    ``rate`` and unit bound ``beta_unit`` (module docstring)."""

    k: float
    gamma: float
    feedforward: str
    p: tuple
    rate: float
    beta_unit: float
    kind: str = "rho_p"

    def to_json(self) -> dict:
        return {"kind": self.kind, "k": self.k, "gamma": self.gamma,
                "feedforward": self.feedforward,
                "p": [[int(i), int(j), float(c)] for (i, j), c in self.p],
                "rate": self.rate, "beta_unit": self.beta_unit}


def certificate_from_json(data) -> EnvelopeCertificate | RhoPCertificate:
    """Rebuild a certificate from :meth:`to_json` data (plain JSON: numbers, strings, lists).

    Raises
    ------
    ValueError
        On any field of the wrong type or shape.
    """
    if not isinstance(data, dict):
        raise ValueError("certificate data must be a JSON object")
    kind = data.get("kind")
    k = _finite_float("k", data.get("k"))
    gamma = _finite_float("gamma", data.get("gamma"))
    ff = data.get("feedforward")
    if ff not in ("exact", "none"):
        raise ValueError(f"certificate field `feedforward` must be 'exact' or 'none', got {ff!r}")
    if kind == "envelope":
        cheb = data.get("chebyshev")
        if not isinstance(cheb, list) or not cheb:
            raise ValueError("certificate field `chebyshev` must be a non-empty list")
        return EnvelopeCertificate(k, gamma, ff, tuple(_finite_float("chebyshev", c)
                                                       for c in cheb),
                                   _finite_float("d_unit", data.get("d_unit")))
    if kind == "rho_p":
        p = data.get("p")
        if not isinstance(p, list) or not p:
            raise ValueError("certificate field `p` must be a non-empty list")
        terms = []
        for term in p:
            if (not isinstance(term, list) or len(term) != 3
                    or not all(isinstance(e, int) and not isinstance(e, bool) and 0 <= e <= 64
                               for e in term[:2])):
                raise ValueError(f"certificate field `p` has a bad term {term!r}")
            terms.append(((term[0], term[1]), _finite_float("p", term[2])))
        return RhoPCertificate(k, gamma, ff, tuple(terms), _finite_float("rate", data.get("rate")),
                               _finite_float("beta_unit", data.get("beta_unit")))
    raise ValueError(f"certificate field `kind` must be 'envelope' or 'rho_p', got {kind!r}")


@dataclass(frozen=True)
class TrackingProof:
    """Outcome of :func:`prove`: ``status`` PASS or INCONCLUSIVE; ``d`` = W * d_unit rounded
    up (None unless PASS); ``covers`` the interval proofs of each condition."""

    status: str
    d: float | None
    d_unit: float | None
    kind: str
    message: str
    covers: tuple
    seconds: float

    def to_dict(self) -> dict:
        return {"status": self.status, "d": self.d, "d_unit": self.d_unit, "kind": self.kind,
                "message": self.message, "conditions": [c.to_dict() for c in self.covers],
                "seconds": self.seconds}


# ----------------------------------------------------------------------------- polynomials


class _Powers:
    """Powers of s, c, t computed once per point (balls or series), shared by every polynomial
    evaluated there."""

    def __init__(self, s, c, t):
        self._base = (s, c, t)
        self._pows = ([arb(1), s], [arb(1), c], [arb(1), t])

    def get(self, var: int, e: int):
        pw = self._pows[var]
        while len(pw) <= e:
            pw.append(pw[-1] * self._base[var])
        return pw[e]


def _theta_poly(poly: dict):
    """Evaluator P -> poly(s, c, t) on a :class:`_Powers` table, for a dict over
    (s, c, t, u_par, u_perp) exponents with no u (works on ``arb`` and ``arb_series``)."""
    terms = [(m[0], m[1], m[2], arb(float(c))) for m, c in poly.items()]

    def ev(P: _Powers):
        total = arb(0)
        for i, j, l, coef in terms:
            term = coef
            if i:
                term = term * P.get(0, i)
            if j:
                term = term * P.get(1, j)
            if l:
                term = term * P.get(2, l)
            total = term + total
        return total
    return ev


def _dynamics(problem: TrackingProblem):
    """(F1, G1, G0 kind) from the CasADi model for ``problem``; refuses data outside the form
    of the module docstring."""
    data = polar_polynomial_data(problem.k, problem.gamma, problem.flag)
    F1, F0 = split_rho(data.F)
    G1, G0 = split_rho(data.G)
    if F0 != {(0, 0, 0, 1, 0): 1.0}:
        raise ValueError(f"rho' has input part {F0}, expected u_par")
    if G0 not in ({}, {(0, 0, 0, 0, 1): 1.0}):
        raise ValueError(f"rho dphi' has input part {G0}, expected u_perp or nothing")
    if any(m[3] or m[4] for m in list(F1) + list(G1)):
        raise ValueError("the rho-coefficients of the error dynamics depend on the input")
    return F1, G1, bool(G0)


def _even(F1, G1) -> bool:
    """F1 even and G1 odd in dphi (parity of s and t exponents): the conditions are then even."""
    return (all((m[0] + m[2]) % 2 == 0 for m in F1) and all((m[0] + m[2]) % 2 == 1 for m in G1))


def _refuse(kind, message, t0) -> TrackingProof:
    return TrackingProof(INCONCLUSIVE, None, None, kind, message, (), time.perf_counter() - t0)


def _matches(problem: TrackingProblem, cert) -> str | None:
    for name in ("k", "gamma", "feedforward"):
        if getattr(cert, name) != getattr(problem, name):
            return (f"certificate was built for {name} = {getattr(cert, name)!r}, the checked "
                    f"problem has {name} = {getattr(problem, name)!r}")
    return None


def scale_bound(W: float, unit: float) -> float:
    """W * unit rounded up (0 for W = 0)."""
    if W == 0:
        return 0.0
    return math.nextafter(float((arb(W) * arb(unit)).upper()), math.inf)


def prove(problem: TrackingProblem, cert) -> TrackingProof:
    """Prove ``cert`` for ``problem`` (module docstring). Never raises on a bad certificate:
    anything that is not proved is INCONCLUSIVE with the reason."""
    t0 = time.perf_counter()
    kind = getattr(cert, "kind", type(cert).__name__)
    if not isinstance(problem, TrackingProblem):
        raise TypeError("`problem` must be a TrackingProblem (see certify.problem.tracking_problem)")
    if not isinstance(cert, (EnvelopeCertificate, RhoPCertificate)):
        return _refuse(kind, f"not a tracking certificate: {type(cert).__name__}", t0)
    why = _matches(problem, cert)
    if why:
        return _refuse(kind, why, t0)
    try:
        F1, G1, has_uperp = _dynamics(problem)
    except ValueError as exc:
        return _refuse(kind, f"error dynamics outside the proved form: {exc}", t0)
    if isinstance(cert, EnvelopeCertificate):
        covers, d_unit, why = _prove_envelope(cert, F1, G1, has_uperp)
    else:
        covers, d_unit, why = _prove_rho_p(cert, F1, G1, has_uperp)
    if why:
        return TrackingProof(INCONCLUSIVE, None, None, kind, why, tuple(covers),
                             time.perf_counter() - t0)
    d = scale_bound(problem.W, d_unit)
    boxes = sum(c.boxes for c in covers)
    return TrackingProof(PASS, d, d_unit, kind,
                         f"proved in interval arithmetic on [-pi, pi] ({len(covers)} conditions, "
                         f"{boxes} boxes): lim sup rho <= {problem.W:g} x {d_unit:.6g} = {d:.6g}",
                         tuple(covers), time.perf_counter() - t0)


#: A certificate that is right is proved in a few hundred boxes (458 for the defaults); a
#: search past these limits is a certificate that does not hold, reported quickly.
MAX_BOXES = 20_000
MIN_WIDTH = 1e-6


def prove_positive(g, lo, hi, *, name):
    return _prove_positive(g, lo, hi, name=name, max_boxes=MAX_BOXES, min_width=MIN_WIDTH)


def _first_failure(covers) -> str | None:
    bad = [c for c in covers if not c.holds]
    return "; ".join(c.message for c in bad) if bad else None


def _prove_envelope(cert: EnvelopeCertificate, F1, G1, has_uperp):
    if has_uperp:
        return [], None, ("an envelope certificate needs exact feed-forward (dphi' free of "
                          "u_perp / rho); this problem has none")
    if not (cert.d_unit > 0):
        return [], None, f"d_unit = {cert.d_unit!r} must be > 0"
    a = [arb(x) for x in cert.chebyshev]
    N = len(a) - 1
    pi = arb.pi()
    # f' = d f / d dphi = sum_j b_j cos((2j+1) psi), dphi = pi cos psi (module docstring)
    b = []
    for j in range(N):
        acc = arb(0)
        for n in range(j + 1, N + 1):
            acc = acc + n * a[n]
        b.append(4 * acc / pi)
    f1, g1 = _theta_poly(F1), _theta_poly(G1)

    def parts(psi):
        theta = pi * psi.cos()
        f = arb(0)
        for n, an in enumerate(a):
            f = f + an * (2 * n * psi).cos()
        fp = arb(0)
        for j, bj in enumerate(b):
            fp = fp + bj * ((2 * j + 1) * psi).cos()
        P = _Powers(theta.sin(), theta.cos(), theta)
        return f, fp, f1(P), g1(P)

    def e1(psi):
        f, fp, F, G = parts(psi)
        return -(F * f - G * fp) - 1

    def e2(psi):
        return parts(psi)[0]

    def e3(psi):
        return cert.d_unit - parts(psi)[0]

    # the conditions are even in dphi when F1 is even and G1 odd (f is even by construction);
    # otherwise the negative half is covered by psi in [pi/2, pi] (dphi = pi cos psi < 0)
    hi = _HALF_PI_UP if _even(F1, G1) else _PI_UP
    covers = [prove_positive(e1, 0.0, hi, name="E1 decrease at the envelope"),
              prove_positive(e2, 0.0, hi, name="E2 f > 0"),
              prove_positive(e3, 0.0, hi, name="E3 f < d_unit")]
    why = _first_failure(covers)
    return covers, (None if why else cert.d_unit), why


def _prove_rho_p(cert: RhoPCertificate, F1, G1, has_uperp):
    if not (cert.rate > 0 and cert.beta_unit > 0):
        return [], None, f"rate {cert.rate!r} and beta_unit {cert.beta_unit!r} must be > 0"
    p = {(i, j, 0, 0, 0): c for (i, j), c in cert.p}
    # p' = c dp/ds - s dp/dc, term by term (exact integer factors times the coefficients)
    pth = {}
    for (i, j, *_), c in p.items():
        if i:
            pth.setdefault((i - 1, j + 1, 0, 0, 0), []).append((i, c))
        if j:
            pth.setdefault((i + 1, j - 1, 0, 0, 0), []).append((-j, c))
    pth_terms = [(m, tuple(v)) for m, v in pth.items()]
    pev, f1, g1 = _theta_poly(p), _theta_poly(F1), _theta_poly(G1)

    def p_theta(P):
        total = arb(0)
        for (i, j, *_), parts_ in pth_terms:
            coef = arb(0)
            for factor, c in parts_:
                coef = coef + arb(c) * factor
            total = total + coef * P.get(0, i) * P.get(1, j)
        return total

    lam = arb(cert.rate)
    lb = lam * arb(cert.beta_unit)

    def parts(theta):
        P = _Powers(theta.sin(), theta.cos(), theta)
        return pev(P), p_theta(P), f1(P), g1(P)

    def c1(theta):
        pv, pt, F, G = parts(theta)
        return -(pv * F + pt * G + lam * pv)

    def c2(theta):
        pv, pt, _, _ = parts(theta)
        sup2 = pv * pv + (pt * pt if has_uperp else 0)
        return lb * lb - sup2

    def c3(theta):
        return parts(theta)[0] - 1

    even_p = all(i % 2 == 0 for (i, j), _ in cert.p)
    lo = 0.0 if (even_p and _even(F1, G1)) else -_PI_UP
    covers = [prove_positive(c1, lo, _PI_UP, name="C1 decrease rate"),
              prove_positive(c2, lo, _PI_UP, name="C2 input bound"),
              prove_positive(c3, lo, _PI_UP, name="C3 p > 1")]
    why = _first_failure(covers)
    return covers, (None if why else cert.beta_unit), why
