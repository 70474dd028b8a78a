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
The program is posed on the whole heading range (no invariant region is assumed: with exact
feed-forward a target passing through the robot resets dphi to pi, so no heading region is
invariant; exact feed-forward is certified by :mod:`~cno_analysis.certify.envelope`, which is
tighter). Each (C) is an SOS identity of :class:`~cno_analysis.certify.sos_program.SOSProgram`;
lam is fixed per solve and chosen by a golden-section search, beta is minimised. Everything is
solved at W = 1 (bounds scale with W).

The solver's answer is only a proposal: :func:`cno_analysis.certify.verify.prove` proves the
resulting :class:`~cno_analysis.certify.verify.RhoPCertificate` (p, lam, beta only) in interval
arithmetic for the checked problem, and a bound is reported as certified only if that passes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field


from ..model.polar import polar_polynomial_data, split_rho
from ..status import INCONCLUSIVE, PASS
from . import polynomial as P
from .golden import golden_section
from .problem import TrackingProblem
from .sos_program import AffineSOSFamily, SOSProgram
from .verify import RhoPCertificate, TrackingProof, prove

__all__ = [
    "VARS",
    "T_CONSTRAINTS",
    "MARGIN",
    "SOSProposal",
    "split_rho",
    "solve_ultimate_bound",
    "certify_ultimate_bound",
    "SOSResult",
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


@dataclass(frozen=True)
class SOSProposal:
    """The solver's answer at one rate (not a certificate): ``solver_status``, the polynomial
    ``p(s, c)`` (exponents over :data:`VARS`), ``rate``, ``beta`` (None unless optimal) and the
    identities' numbers, kept for diagnostics and the benchmarks only."""

    solver_status: str
    p: dict
    rate: float
    beta: float | None
    identities: tuple
    margins: dict
    timings: dict

    def certificate(self, problem: TrackingProblem) -> RhoPCertificate:
        """The data the checker proves: p, lam and beta only."""
        terms = tuple(sorted(((m[S], m[C]), float(c)) for m, c in self.p.items()))
        return RhoPCertificate(problem.k, problem.gamma, problem.feedforward, terms,
                               float(self.rate), float(self.beta))


@dataclass(frozen=True)
class SOSResult:
    """Outcome of :func:`certify_ultimate_bound`: the proved certificate (or None), its
    interval proof, the best solver proposal and the search's timings."""

    certificate: RhoPCertificate | None
    proof: TrackingProof | None
    proposal: SOSProposal | None
    message: str
    timings: dict = field(default_factory=dict)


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
                         margin: float = MARGIN, symmetric: bool = True,
                         backend: str = "clarabel") -> SOSProposal:
    """One SOS solve of (C1)-(C3) on the whole heading range at a fixed rate ``lam``;
    minimises beta. A proposal only (:func:`cno_analysis.certify.verify.prove` decides).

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
    symmetric : bool
        Use the mirror symmetry dphi -> -dphi when the data have it (checked): block-diagonal
        Gram matrices, even p (:func:`_reduce_by_symmetry`). Exact, only faster.
    backend : str
        ``"clarabel"`` (Clarabel on the assembled conic data) or ``"cvxpy"`` (the same
        system through cvxpy; the cross-check); see
        :meth:`~cno_analysis.certify.sos_program.SOSProgram.solve`.
    """
    t0 = time.perf_counter()
    built = _build_program(F, G, W, rate, p_degree=p_degree, margin=margin, symmetric=symmetric)
    sol = built.program.solve(built.objective, backend=backend)
    return _proposal(built, sol, rate=rate, t0=t0)


@dataclass
class _Built:
    """One (C1)-(C3) program and the keys to read its answer."""

    program: SOSProgram
    p_basis: list
    p_keys: list
    beta: tuple
    margins: dict

    @property
    def objective(self) -> dict:
        return {self.beta: 1.0}


def _build_program(F, G, W, rate, *, p_degree, margin=MARGIN, symmetric=True,
                   c2_multiplier_degree=None) -> _Built:
    """The SOS program of (C1)-(C3) at decay rate ``rate``; its data are affine in ``rate``
    (:class:`~cno_analysis.certify.sos_program.AffineSOSFamily` relies on that).
    ``c2_multiplier_degree`` overrides the degree of (C2)'s circle multiplier (default: the
    identity's degree - 2, all it can use; tests compare with the old degree 2 half + 2)."""
    F1, F0 = split_rho(F)
    G1, G0 = split_rho(G)
    prog = SOSProgram(VARS)
    sym = symmetric and _is_symmetric(F, G)
    reduce = _reduce_by_symmetry if sym else (lambda terms: terms)
    p_basis = [m for m in _trig_basis(p_degree) if not sym or _parity(m) == 0]
    p_lin, p_keys = prog.free_poly("p", p_basis)
    (beta,) = prog.free("beta", 1)
    pth = _p_theta_lin(p_lin)
    eps1, eps2, eps3 = margin * rate, margin * rate * max(W, 1e-6), margin
    half = p_degree // 2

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
    prog.identity("C1_rate", c1, reduce(terms1))

    # (C2) on (s, c, u)
    c2 = P.lin_scale(P.lin_add(P.lin_mul(p_lin, F0), P.lin_mul(pth, G0)), -1.0)
    c2 = P.lin_add(c2, {_mono(): {beta: rate, P.ONE: -eps2}})
    trig = P.monomials(5, half, among=(S, C), max_exp=cap)
    lin_u = [_mono(), _mono(u_par=1), _mono(u_perp=1)]
    b2 = sorted({tuple(x + y for x, y in zip(m, l)) for m in trig for l in lin_u},
                key=lambda e: (sum(e), e))
    disk = _poly((W * W, {}), (-1.0, {"u_par": 2}), (-1.0, {"u_perp": 2}))
    # sigma2 and tau2 * disk have degree 2 half + 2 (the target p F0 + p_th G0 one less), so
    # mu2 (s^2 + c^2 - 1) needs degree 2 half: any higher part of mu2 would leave its top
    # homogeneous part times s^2 + c^2, which nothing else cancels (it must vanish)
    top2 = 2 * half + 2
    mu2_degree = top2 - 2 if c2_multiplier_degree is None else c2_multiplier_degree
    terms2 = [("sos", "sigma2", b2, {_mono(): 1.0}),
              ("sos", "tau2[|u|<=W]", trig, disk),
              ("free", "mu2", P.monomials(5, mu2_degree, among=(S, C, A, B),
                                          max_exp={A: 2, B: 2}), CIRCLE)]
    prog.identity("C2_input", c2, reduce(terms2))

    # (C3) p >= 1 + eps3 on the circle
    c3 = P.lin_add(p_lin, P.lin_const({_mono(): -1.0 - eps3}))
    prog.identity("C3_positive", c3, reduce([("sos", "sigma3", trig, {_mono(): 1.0}),
                                             ("free", "mu3", P.monomials(5, max(p_degree - 2, 0),
                                                                         among=(S, C)),
                                              CIRCLE)]))
    return _Built(prog, p_basis, p_keys, beta,
                  {"C1_rate": eps1, "C2_input": eps2, "C3_positive": eps3})


def _proposal(built: _Built, sol, *, rate, t0) -> SOSProposal:
    """The solver's answer as a proposal."""
    ok = sol.status == "optimal"
    p_num = {m: sol.values[k] for m, k in zip(built.p_basis, built.p_keys)} if ok else {}
    b_val = sol.values.get(built.beta) if ok else None
    return SOSProposal(solver_status=sol.status, p=p_num, rate=rate, beta=b_val,
                       identities=tuple(sol.identities), margins=dict(built.margins),
                       timings={"build": sol.build_time, "prepare": sol.prepare_time,
                                "solve": sol.solve_time, "total": time.perf_counter() - t0})


def certify_ultimate_bound(problem: TrackingProblem, *, p_degree: int = 4, rates: int = 6,
                           compile_once: bool = True, prove_it: bool = True,
                           backend: str = "clarabel") -> SOSResult:
    """The smallest d over a golden-section search of the rate lam in (0, gamma], for
    ``problem`` at W = 1, then the interval proof of the best proposal.

    ``compile_once`` (default) solves every rate with one
    :class:`~cno_analysis.certify.sos_program.AffineSOSFamily` (with ``backend="cvxpy"`` that
    canonicalises once; with Clarabel it reuses the conic layout); ``False`` builds and solves a
    fresh program per rate (same answers). If the best proposal fails its proof, the next best
    are tried.

    Examples
    --------
    >>> from cno_analysis.certify.problem import TrackingProblem
    >>> res = certify_ultimate_bound(TrackingProblem(5.0, 5.0, "none", 1.0))
    >>> res.proof.status, round(res.certificate.beta_unit, 2)
    ('pass', 0.68)
    """
    t0 = time.perf_counter()
    unit = problem.unit()
    data = polar_polynomial_data(unit.k, unit.gamma, unit.flag)
    fit = time.perf_counter() - t0
    F, G = data.F, data.G
    W = 1.0
    gamma = unit.gamma
    cache: dict = {}
    lo, hi = 0.02 * gamma, gamma
    family: list = []

    def run(lam):
        if lam not in cache:
            t1 = time.perf_counter()
            built = _build_program(F, G, W, lam, p_degree=p_degree)
            if not compile_once:
                sol = built.program.solve(built.objective, backend=backend)
            else:
                if not family:
                    # every lam solves the same program up to data affine in lam
                    family.append(AffineSOSFamily(
                        lambda r: _build_program(F, G, W, r, p_degree=p_degree).program,
                        0.02 * gamma, gamma, objective=built.objective, backend=backend))
                sol = family[0].solve(lam, built.program)
            cache[lam] = _proposal(built, sol, rate=lam, t0=t1)
        return cache[lam]

    def score(lam):
        c = run(lam)
        return c.beta if c.solver_status == "optimal" and c.beta is not None else math.inf

    golden_section(score, lo, hi, max(rates - 2, 0))
    timings = {"fit": fit, "search_total": time.perf_counter() - t0, "n_solves": len(cache)}
    ranked = sorted((c for c in cache.values() if math.isfinite(score(c.rate))),
                    key=lambda c: score(c.rate))
    if not ranked:
        statuses = sorted({c.solver_status for c in cache.values()})
        return SOSResult(None, None, None, f"no rate in (0, {gamma:.3g}] gave an optimal SOS "
                         f"solution (statuses: {statuses})", timings)
    if not prove_it:
        return SOSResult(None, None, ranked[0], "not proved (prove_it=False)", timings)
    messages = []
    for prop in ranked[:3]:
        cert = prop.certificate(unit)
        proof = prove(unit, cert)
        timings["prove"] = timings.get("prove", 0.0) + proof.seconds
        if proof.status == PASS:
            return SOSResult(cert, proof, prop, proof.message, timings)
        messages.append(f"lam = {prop.rate:.4g}: {proof.message}")
    return SOSResult(None, None, ranked[0], "solver proposals not proved: " + "; ".join(messages),
                     timings)
