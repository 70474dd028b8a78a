"""SOS certificate of the ultimate bound lim sup rho <= d of (eq. 5) for the nonlinear error
dynamics, for every target motion with |u| <= W.

Certificate (derivation in ``proofs/tracking.md``, section "SOS"). Write the dynamics as
rho' = F and rho dphi' = G with F, G polynomial in (rho, s, c, t, u_par, u_perp), s = sin dphi,
c = cos dphi, t = dphi (data from the CasADi model, :func:`polar_polynomial_data`); both are
affine in rho: F = rho F1 + F0, G = rho G1 + G0. Take V = rho p(s, c) with p a trigonometric
polynomial. Along solutions with rho > 0,

    V' + lam (V - beta) = rho [p F1 + p_th G1 + lam p] + [p F0 + p_th G0 - lam beta],

p_th = c dp/ds - s dp/dc. If, on the semialgebraic set that contains every reachable
(s, c, t, u),

    (C1)  -(p F1 + p_th G1 + lam p)          >= eps1,
    (C2)  lam beta - (p F0 + p_th G0)          >= eps2  for u_par^2 + u_perp^2 <= W^2,
    (C3)  p - 1                                >= eps3,

then V' <= -lam (V - beta), so lim sup V <= beta and lim sup rho <= beta / min p <= beta = d.
Trig terms: s^2 + c^2 = 1 (free multipliers) and t tied to (s, c) by inequalities valid for
t in [-pi, pi] (``T_CONSTRAINTS``); the input bound by the S-procedure with an SOS multiplier.
With exact feed-forward, |dphi| is non-increasing, so the region c >= c0 is invariant and is
added with an SOS multiplier (the cascade argument). Each (C) is an SOS identity of
:class:`~cno_analysis.certify.polynomial.SOSProgram`; lam is fixed per solve and chosen by a
golden-section search, beta is minimised.

The solver's answer is only a proposal: :func:`cno_analysis.certify.validate.validate_ultimate_bound`
re-checks it from its numbers, and a bound is reported as certified only if that passes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field


from ..status import INCONCLUSIVE, PASS
from . import polynomial as P

__all__ = [
    "VARS",
    "T_CONSTRAINTS",
    "MARGIN",
    "UltimateBoundCertificate",
    "split_rho",
    "solve_ultimate_bound",
    "certify_ultimate_bound",
]

#: Indeterminates of the certificate: s = sin dphi, c = cos dphi, t = dphi, the target velocity.
VARS = ("s", "c", "t", "u_par", "u_perp")
S, C, T, A, B = range(5)


def _mono(**e) -> tuple:
    return tuple(e.get(n, 0) for n in VARS)


def _poly(*terms) -> dict:
    """Polynomial from (coef, {var: exp}) pairs."""
    return P.padd(*({_mono(**e): c} for c, e in terms))


#: Valid for every t in [-pi, pi] with s = sin t, c = cos t (proofs/tracking.md, "Trig"):
#: t s >= s^2 (|t| >= |sin t|, same sign); t^2 >= 2 (1 - c) (= 4 sin^2(t/2));
#: t^2 <= (pi^2 / 2)(1 - c) (Jordan: |sin(t/2)| >= |t| / pi).
T_CONSTRAINTS = {
    "t_s_ge_s2": _poly((1.0, {"t": 1, "s": 1}), (-1.0, {"s": 2})),
    "t2_ge_2(1-c)": _poly((1.0, {"t": 2}), (-2.0, {}), (2.0, {"c": 1})),
    "t2_le_pi2/2(1-c)": _poly((math.pi ** 2 / 2, {}), (-math.pi ** 2 / 2, {"c": 1}),
                              (-1.0, {"t": 2})),
}
CIRCLE = _poly((1.0, {"s": 2}), (1.0, {"c": 2}), (-1.0, {}))

#: Relative margins demanded of the solver in (C1)-(C3), so that the identity survives the
#: solver's ~1e-8 residuals and rounding; the validator checks margin > error bound.
MARGIN = 1e-3


def split_rho(poly6: dict) -> tuple[dict, dict]:
    """Split a polynomial in (rho, s, c, t, u_par, u_perp), affine in rho, into (coefficient of
    rho, rest), each in :data:`VARS`."""
    p1, p0 = {}, {}
    for m, c in poly6.items():
        if m[0] > 1:
            raise ValueError("polynomial is not affine in rho")
        (p1 if m[0] == 1 else p0)[tuple(m[1:])] = c
    return p1, p0


@dataclass
class UltimateBoundCertificate:
    """An SOS certificate proposal and its numbers.

    Attributes
    ----------
    status : str
        ``pass`` only after validation (set by :func:`certify_ultimate_bound`);
        ``inconclusive`` otherwise.
    solver_status : str
    d : float or None
        Certified lim sup rho (= beta; p >= 1).
    delta : float
        Certified lim sup |dphi|: 0 with exact feed-forward (|dphi| decays as e^{-kt}), pi
        without (no heading bound is certified: see proofs/tracking.md).
    p : dict
        The polynomial p(s, c) of V = rho p (exponents over :data:`VARS`).
    rate, beta : float
    identities : list
        :class:`~cno_analysis.certify.polynomial.IdentityNumbers` of (C1)-(C3).
    margins : dict
        eps1, eps2, eps3 demanded.
    W, c_min : float
        Input bound; region c >= c_min (-1 for the whole circle).
    F, G : dict
        The dynamics data used ((rho, s, c, t, u) exponents).
    message, timings, validation
    """

    status: str
    solver_status: str
    message: str
    d: float | None
    delta: float
    p: dict
    rate: float
    beta: float | None
    identities: list
    margins: dict
    W: float
    c_min: float
    F: dict
    G: dict
    feedforward: float
    timings: dict = field(default_factory=dict)
    validation: object = None

    def to_dict(self) -> dict:
        return {"status": self.status, "solver_status": self.solver_status, "d": self.d,
                "delta": self.delta, "rate": self.rate, "beta": self.beta,
                "p_degree": max((sum(m) for m in self.p), default=0), "c_min": self.c_min,
                "message": self.message, "timings_s": self.timings}


def _trig_basis(deg: int) -> list:
    return P.monomials(5, deg, among=(S, C), max_exp={C: 1})


def _parity(m) -> int:
    """Parity under the symmetry (s, t, u_perp) -> -(s, t, u_perp) (dphi -> -dphi)."""
    return (m[S] + m[T] + m[B]) % 2


def _is_symmetric(F: dict, G: dict) -> bool:
    """rho' even and rho dphi' odd under dphi -> -dphi, u_perp -> -u_perp (mirror image)."""
    return (all(_parity(m[1:]) == 0 for m in F) and all(_parity(m[1:]) == 1 for m in G))


def _reduce_by_symmetry(terms):
    """Symmetry reduction: when the problem is invariant under the mirror (s, t, u_perp) ->
    -(s, t, u_perp), the average of a solution and its mirror image is a solution, so invariant
    multipliers suffice: SOS Gram matrices are block diagonal by parity (two smaller blocks)
    and free multipliers keep only even monomials."""
    out = []
    for kind, name, basis, factor in terms:
        if kind == "sos":
            for par, tag in ((0, "even"), (1, "odd")):
                part = [m for m in basis if _parity(m) == par]
                if part:
                    out.append(("sos", f"{name}[{tag}]", part, factor))
        else:
            out.append((kind, name, [m for m in basis if _parity(m) == 0], factor))
    return out


def _p_theta_lin(p_lin: dict) -> dict:
    """p_th = c dp/ds - s dp/dc on a linear polynomial."""
    return P.lin_add(P.lin_mul(P.lin_deriv(p_lin, S), _poly((1.0, {"c": 1}))),
                     P.lin_mul(P.lin_deriv(p_lin, C), _poly((-1.0, {"s": 1}))))


def solve_ultimate_bound(F: dict, G: dict, W: float, rate: float, *, p_degree: int = 4,
                         c_min: float = -1.0, margin: float = MARGIN,
                         feedforward: float = 0.0, symmetric: bool = True
                         ) -> UltimateBoundCertificate:
    """One SOS solve of (C1)-(C3) at a fixed rate ``lam``; minimises beta. Not validated.

    Parameters
    ----------
    F, G : dict
        rho' and rho dphi' over (rho, s, c, t, u_par, u_perp), affine in rho.
    W : float
        |u| <= W.
    rate : float
        lam > 0.
    p_degree : int
        Degree of p(s, c) (even).
    c_min : float
        Restrict to c >= c_min (an invariant region; -1 = none).
    symmetric : bool
        Use the mirror symmetry dphi -> -dphi when the data have it (checked): block-diagonal
        Gram matrices, even p (:func:`_reduce_by_symmetry`). Exact, only faster.
    """
    t0 = time.perf_counter()
    built = _build_program(F, G, W, rate, p_degree=p_degree, c_min=c_min, margin=margin,
                           symmetric=symmetric)
    sol = built.program.solve(built.objective)
    return _proposal(built, sol, W=W, rate=rate, c_min=c_min, F=F, G=G,
                     feedforward=feedforward, t0=t0)


@dataclass
class _Built:
    """One (C1)-(C3) program and the keys to read its answer."""

    program: P.SOSProgram
    p_basis: list
    p_keys: list
    beta: tuple
    margins: dict

    @property
    def objective(self) -> dict:
        return {self.beta: 1.0}


def _build_program(F, G, W, rate, *, p_degree, c_min, margin=MARGIN, symmetric=True) -> _Built:
    """The SOS program of (C1)-(C3) at decay rate ``rate``; its data are affine in ``rate``
    (:class:`~cno_analysis.certify.polynomial.AffineSOSFamily` relies on that)."""
    F1, F0 = split_rho(F)
    G1, G0 = split_rho(G)
    prog = P.SOSProgram(VARS)
    sym = symmetric and _is_symmetric(F, G)
    reduce = _reduce_by_symmetry if sym else (lambda terms: terms)
    p_basis = [m for m in _trig_basis(p_degree) if not sym or _parity(m) == 0]
    p_lin, p_keys = prog.free_poly("p", p_basis)
    (beta,) = prog.free("beta", 1)
    pth = _p_theta_lin(p_lin)
    eps1, eps2, eps3 = margin * rate, margin * rate * max(W, 1e-6), margin
    half = p_degree // 2
    region = c_min > -1.0
    cgeq = _poly((1.0, {"c": 1}), (-c_min, {}))

    # (C1) on (s, c, t)
    c1 = P.lin_scale(P.lin_add(P.lin_mul(p_lin, F1), P.lin_mul(pth, G1),
                               P.lin_scale(p_lin, rate)), -1.0)
    c1 = P.lin_add(c1, P.lin_const({_mono(): -eps1}))
    deg1 = max(p_degree + max((sum(m) for m in P.padd(F1, G1)), default=0), 2)
    # Gram bases with c-exponent <= 1: on the circle c^2 = 1 - s^2, so a basis with higher
    # powers of c spans nothing more (the free multipliers of s^2 + c^2 - 1 absorb the rest).
    cap = {C: 1}
    b1 = P.monomials(5, (deg1 + 1) // 2, among=(S, C, T), max_exp=cap)
    bm = P.monomials(5, max((deg1 - 2) // 2, 0), among=(S, C, T), max_exp=cap)
    terms1 = [("sos", "sigma1", b1, {_mono(): 1.0})]
    terms1 += [("sos", f"tau1[{n}]", bm, g) for n, g in T_CONSTRAINTS.items()]
    # multipliers of s^2 + c^2 - 1 of degree (identity degree - 2): higher terms would have
    # to cancel among themselves
    top1 = 2 * ((deg1 + 1) // 2)
    terms1.append(("free", "mu1", P.monomials(5, top1 - 2, among=(S, C, T)), CIRCLE))
    if region:
        terms1.append(("sos", "tau1[c>=c0]", P.monomials(5, max((deg1 - 1) // 2, 0),
                                                          among=(S, C, T), max_exp=cap), cgeq))
    prog.identity("C1_rate", c1, reduce(terms1))

    # (C2) on (s, c, u)
    c2 = P.lin_scale(P.lin_add(P.lin_mul(p_lin, F0), P.lin_mul(pth, G0)), -1.0)
    c2 = P.lin_add(c2, {_mono(): {beta: rate, P.ONE: -eps2}})
    trig = P.monomials(5, half, among=(S, C), max_exp=cap)
    lin_u = [_mono(), _mono(u_par=1), _mono(u_perp=1)]
    b2 = sorted({tuple(x + y for x, y in zip(m, l)) for m in trig for l in lin_u},
                key=lambda e: (sum(e), e))
    disk = _poly((W * W, {}), (-1.0, {"u_par": 2}), (-1.0, {"u_perp": 2}))
    terms2 = [("sos", "sigma2", b2, {_mono(): 1.0}),
              ("sos", "tau2[|u|<=W]", trig, disk),
              ("free", "mu2", P.monomials(5, 2 * half + 2, among=(S, C, A, B),
                                          max_exp={A: 2, B: 2}), CIRCLE)]
    if region:
        terms2.append(("sos", "tau2[c>=c0]", b2 if p_degree >= 2 else lin_u, cgeq))
    prog.identity("C2_input", c2, reduce(terms2))

    # (C3) p >= 1 + eps3 on the circle
    c3 = P.lin_add(p_lin, P.lin_const({_mono(): -1.0 - eps3}))
    prog.identity("C3_positive", c3, reduce([("sos", "sigma3", trig, {_mono(): 1.0}),
                                             ("free", "mu3", P.monomials(5, max(p_degree - 2, 0),
                                                                         among=(S, C)),
                                              CIRCLE)]))
    return _Built(prog, p_basis, p_keys, beta,
                  {"C1_rate": eps1, "C2_input": eps2, "C3_positive": eps3})


def _proposal(built: _Built, sol, *, W, rate, c_min, F, G, feedforward, t0
              ) -> UltimateBoundCertificate:
    """The solver's answer as a (not yet validated) certificate."""
    ok = sol.status == "optimal"
    p_num = {m: sol.values[k] for m, k in zip(built.p_basis, built.p_keys)} if ok else {}
    b_val = sol.values.get(built.beta) if ok else None
    return UltimateBoundCertificate(
        status=INCONCLUSIVE, solver_status=sol.status,
        message="not validated yet" if ok else f"solver status {sol.status!r}",
        d=b_val, delta=0.0 if feedforward else math.pi, p=p_num, rate=rate, beta=b_val,
        identities=sol.identities, margins=dict(built.margins),
        W=W, c_min=c_min, F=F, G=G, feedforward=feedforward,
        timings={"build": sol.build_time, "solve": sol.solve_time,
                 "total": time.perf_counter() - t0})


def certify_ultimate_bound(F: dict, G: dict, W: float, k: float, gamma: float, *,
                           feedforward: float, p_degree: int | None = None,
                           c_min: float | None = None, rates: int | None = None,
                           validate: bool = True, compile_once: bool = True
                           ) -> UltimateBoundCertificate:
    """The smallest certified d over a golden-section search of the rate lam in (0, gamma].

    With exact feed-forward the region c >= c_min (default cos 0.1, so d <= W / (0.990 gamma))
    is used and p is constant (degree 0); without, the whole circle and p of degree 4.
    The returned certificate has ``status == "pass"`` only if
    :func:`~cno_analysis.certify.validate.validate_ultimate_bound` accepted it.
    ``compile_once`` (default) solves every rate with one
    :class:`~cno_analysis.certify.polynomial.AffineSOSFamily`; ``False`` builds and solves a
    fresh program per rate (the baseline of ``benchmarks/bench_sos.py``; same answers).

    Examples
    --------
    >>> from cno_analysis.tracking.error_dynamics import polar_polynomial_data
    >>> data = polar_polynomial_data(5.0, 5.0, 1.0)
    >>> cert = certify_ultimate_bound(data.F, data.G, 1.0, 5.0, 5.0, feedforward=1.0)
    >>> cert.status, round(cert.d, 3)   # W / (gamma cos^2 0.1) = 0.2020, plus margins and search
    ('pass', 0.204)
    """
    t0 = time.perf_counter()
    if feedforward:
        c_min = math.cos(0.1) if c_min is None else c_min
        p_degree = 0 if p_degree is None else p_degree
    else:
        c_min = -1.0 if c_min is None else c_min
        p_degree = 4 if p_degree is None else p_degree
    rates = (10 if feedforward else 6) if rates is None else rates
    cache: dict = {}
    # exact ff: lam <= gamma c_min^2 is necessary ((C1) at c = 1), so search [gamma/2, gamma]
    lo, hi = (0.5 * gamma if feedforward else 0.02 * gamma), gamma
    family = None
    if compile_once:
        # every lam solves the same program up to data affine in lam: canonicalise it once
        family = P.AffineSOSFamily(
            lambda lam: _build_program(F, G, W, lam, p_degree=p_degree, c_min=c_min).program,
            lo, hi, objective=_build_program(F, G, W, hi, p_degree=p_degree,
                                             c_min=c_min).objective)

    def run(lam):
        if lam not in cache:
            if family is None:
                cache[lam] = solve_ultimate_bound(F, G, W, lam, p_degree=p_degree,
                                                  c_min=c_min, feedforward=feedforward)
            else:
                t1 = time.perf_counter()
                built = _build_program(F, G, W, lam, p_degree=p_degree, c_min=c_min)
                cache[lam] = _proposal(built, family.solve(lam, built.program), W=W, rate=lam,
                                       c_min=c_min, F=F, G=G, feedforward=feedforward, t0=t1)
        return cache[lam]

    def score(lam):
        c = run(lam)
        return c.beta if c.solver_status == "optimal" and c.beta is not None else math.inf

    g = (math.sqrt(5) - 1) / 2
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = score(x1), score(x2)
    for _ in range(max(rates - 2, 0)):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = score(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = score(x2)
    best = min(cache.values(), key=lambda c: score(c.rate))
    best.timings["search_total"] = time.perf_counter() - t0
    best.timings["n_solves"] = len(cache)
    if best.solver_status != "optimal":
        best.status = INCONCLUSIVE
        best.message = (f"no rate in the searched range up to {gamma:.3g} gave an optimal SOS "
                        f"solution (statuses: {sorted({c.solver_status for c in cache.values()})})")
        best.d = None
        return best
    if validate:
        revalidate(best, k=k, gamma=gamma)
    return best


def revalidate(cert: UltimateBoundCertificate, *, k: float, gamma: float) -> UltimateBoundCertificate:
    """Set ``cert.status`` from a fresh :func:`~cno_analysis.certify.validate.validate_ultimate_bound`
    (``pass`` only if it accepts; ``d`` is then beta). Used on new solver answers and on
    proposals read back from :mod:`cno_analysis.certify.store` alike."""
    from .validate import validate_ultimate_bound

    v = validate_ultimate_bound(cert, k=k, gamma=gamma)
    cert.validation = v
    cert.timings["validate"] = v.time
    if v.status == PASS:
        cert.status = PASS
        cert.d = cert.beta
        cert.message = (f"V = rho p(dphi), V' <= -{cert.rate:.4g} (V - {cert.beta:.6g}); "
                        f"validated: {v.message}")
    else:
        cert.status = INCONCLUSIVE
        cert.message = f"solver proposed d = {cert.beta:.6g} but validation failed: {v.message}"
        cert.d = None
    return cert
