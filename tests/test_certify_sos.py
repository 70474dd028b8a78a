"""The SOS certificate of the ultimate bound without feed-forward (certify/sos.py), the SOS
machinery it is built on (certify/polynomial.py, certify/sos_program.py), and its interval
proof (certify/verify.py).

Ladder (STYLE.md, after Drake's SOS tests): small programs with known optima, an infeasible
one, the certificate of the default gains against the simulated worst case, a scaled one (W),
a badly scaled one, a degenerate one (W = 0), and problems built to be infeasible. Pinned
solver: Clarabel (SOSProgram.solve default). Tampering with certificates: test_certify_proof.py.
"""

import dataclasses
import math

import numpy as np
import pytest

from cno_analysis.certify import polynomial as P
from cno_analysis.certify import sos
from cno_analysis.certify import sos_program as SP
from cno_analysis.certify.problem import TrackingProblem
from cno_analysis.certify.verify import prove
from cno_analysis.model.polar import polar_polynomial_data
from cno_analysis.params import DEFAULT
from cno_analysis.status import INCONCLUSIVE, PASS
from cno_analysis.tracking import adversary, bounds
from cno_analysis.tracking.tolerances import STEADY_RTOL


def result_for(k, g, W=1.0, **kw):
    return sos.certify_ultimate_bound(TrackingProblem(k, g, "none", W), **kw)


@pytest.fixture(scope="module")
def nf_result():
    return result_for(5.0, 5.0)


def test_small_program_with_known_optimum():
    # max g s.t. x^4 - 3 x^2 + 2 - g is SOS: min over x of x^4 - 3x^2 + 2 is -1/4 at x^2 = 3/2
    prog = SP.SOSProgram(["x"])
    (g,) = prog.free("g", 1)
    target = P.lin_add(P.lin_const({(4,): 1.0, (2,): -3.0, (0,): 2.0}), {(0,): {g: -1.0}})
    prog.identity("quartic", target, [("sos", "sigma", [(0,), (1,), (2,)], {(0,): 1.0})])
    sol = prog.solve({g: -1.0})
    assert sol.status == "optimal"
    assert sol.values[g] == pytest.approx(-0.25, abs=1e-6)


def test_infeasible_small_program_is_reported():
    # x^2 - 1 is not SOS (negative at 0)
    prog = SP.SOSProgram(["x"])
    prog.identity("neg", P.lin_const({(2,): 1.0, (0,): -1.0}),
                  [("sos", "sigma", [(0,), (1,)], {(0,): 1.0})])
    assert prog.solve().status in ("infeasible", "infeasible_inaccurate")


@pytest.mark.parametrize("name,g", list(sos.T_CONSTRAINTS.items()))
def test_trig_constraints_hold_on_the_whole_circle(name, g):
    # proofs/tracking.md "Trig": each g >= 0 for t in [-pi, pi], s = sin t, c = cos t
    t = np.linspace(-math.pi, math.pi, 200001)
    X = np.zeros((t.size, 5))
    X[:, 0], X[:, 1], X[:, 2] = np.sin(t), np.cos(t), t
    assert np.min(P.peval(g, X)) >= -1e-12


@pytest.mark.parametrize("backend", SP.BACKENDS)
def test_affine_family_reproduces_direct_solves(backend):
    # max g s.t. x^4 - t x^2 + 2 - g is SOS: data affine in t; the optimum is 2 - t^2/4 (t > 0)
    fam = SP.AffineSOSFamily(_quartic, 1.0, 2.0, objective={("f", 0): -1.0}, backend=backend)
    for t in (0.5, 3.0, 4.0):
        sol = fam.solve(t)
        direct = _quartic(t).solve({("f", 0): -1.0}, backend=backend)
        assert sol.status == direct.status == "optimal"
        assert sol.backend == direct.backend == backend
        assert sol.values[("f", 0)] == pytest.approx(2 - t * t / 4, abs=1e-6)
        assert sol.values[("f", 0)] == pytest.approx(direct.values[("f", 0)], abs=1e-7)
        # the numbers read back belong to build(t)'s identities
        assert sol.identities[0].target[(2,)] == pytest.approx(-t)


def test_affine_family_rejects_data_it_cannot_answer():
    # cvxpy interpolates A(t): data not affine in t are refused
    fam = SP.AffineSOSFamily(lambda t: _quartic(t, power=2), 1.0, 2.0,
                             objective={("f", 0): -1.0}, backend="cvxpy")
    with pytest.raises(ValueError, match="not affine"):
        fam.solve(3.0)
    # Clarabel solves build(t)'s own matrices, but only for one variable layout
    fam = SP.AffineSOSFamily(_quartic, 1.0, 2.0, objective={("f", 0): -1.0})
    assert fam.solve(3.0).status == "optimal"
    bigger = SP.SOSProgram(["x"])
    bigger.free("g", 2)
    bigger.identity("q", P.lin_const({(2,): 1.0}), [("sos", "s", [(0,), (1,)], {(0,): 1.0})])
    with pytest.raises(ValueError, match="same variables"):
        fam.solve(3.0, bigger)
    with pytest.raises(ValueError, match="t must be finite"):
        fam.solve(math.nan)
    with pytest.raises(ValueError, match="backend"):
        SP.AffineSOSFamily(_quartic, 1.0, 2.0, backend="mosek")


def _quartic(t, power=1):
    """max g s.t. x^4 - t^power x^2 + 2 - g is SOS (optimum 2 - t^2/4 for 0 < t, power 1)."""
    prog = SP.SOSProgram(["x"])
    (g,) = prog.free("g", 1)
    target = P.lin_add(P.lin_const({(4,): 1.0, (2,): -t ** power, (0,): 2.0}),
                       {(0,): {g: -1.0}})
    prog.identity("quartic", target, [("sos", "sigma", [(0,), (1,), (2,)], {(0,): 1.0})])
    return prog


def _identity_residual(ident) -> float:
    """max |coefficient| of target - sum sigma g - sum mu h, from the numbers read back."""
    lhs = dict(ident.target)
    for _, basis, Q, g in ident.sos:
        sigma = P.padd(*({tuple(a + b for a, b in zip(za, zb)): Q[i, j]}
                         for i, za in enumerate(basis) for j, zb in enumerate(basis)))
        lhs = P.padd(lhs, P.pscale(P.pmul(sigma, g), -1.0))
    for _, mu, h in ident.free:
        lhs = P.padd(lhs, P.pscale(P.pmul(mu, h), -1.0))
    return max(abs(v) for v in lhs.values())


def test_scaled_svec_is_clarabels_convention():
    # Clarabel's PSDTriangleConeT: upper triangle by columns, off-diagonals times sqrt 2, so
    # that <svec X, svec Y> = trace(X Y); T maps it to the column-major full matrix
    rng = np.random.default_rng(3)
    sizes = [1, 2, 5]
    T, n = SP.svec_map(sizes, 2)
    assert n == 2 + 1 + 3 + 15
    Xs = [rng.normal(size=(m, m)) for m in sizes]
    Xs = [X + X.T for X in Xs]
    Ys = [rng.normal(size=(m, m)) for m in sizes]
    Ys = [Y + Y.T for Y in Ys]
    free = rng.normal(size=2)

    def svec(M):
        m = M.shape[0]
        return np.array([M[i, j] * (1.0 if i == j else math.sqrt(2.0))
                         for j in range(m) for i in range(j + 1)])

    x = np.concatenate([free] + [svec(X) for X in Xs])
    full = T @ x
    assert np.array_equal(full[:2], free)
    off = 2
    for X, Y in zip(Xs, Ys):
        m = X.shape[0]
        np.testing.assert_allclose(full[off:off + m * m], X.flatten(order="F"), rtol=1e-15)
        np.testing.assert_allclose(SP.unsvec(svec(X), m), X, rtol=1e-15)
        # one rounding per product, m^2 terms of size ~ 10: 1e-12 absolute is generous
        assert svec(X) @ svec(Y) == pytest.approx(np.trace(X @ Y), abs=1e-12)
        off += m * m


@pytest.mark.parametrize("backend", SP.BACKENDS)
def test_small_programs_on_both_backends(backend):
    # known optimum, and the numbers read back satisfy the identity with PSD Gram matrices
    sol = _quartic(3.0).solve({("f", 0): -1.0}, backend=backend)
    assert sol.status == "optimal" and sol.backend == backend
    # min over x of x^4 - 3x^2 + 2 = -1/4; Clarabel stops at gap and residuals <= 1e-8
    assert sol.values[("f", 0)] == pytest.approx(-0.25, abs=1e-6)
    (ident,) = sol.identities
    assert _identity_residual(ident) <= 1e-7
    for _, _, Q, _ in ident.sos:
        assert np.linalg.eigvalsh(Q).min() >= -1e-7
    # infeasible: x^2 - 1 is not SOS
    prog = SP.SOSProgram(["x"])
    prog.identity("neg", P.lin_const({(2,): 1.0, (0,): -1.0}),
                  [("sos", "sigma", [(0,), (1,)], {(0,): 1.0})])
    sol = prog.solve(backend=backend)
    assert sol.status == "infeasible" and sol.values == {} and sol.identities == []
    assert sol.objective == math.inf
    # unbounded: the objective's variable enters no identity
    prog = SP.SOSProgram(["x"])
    (g,) = prog.free("g", 1)
    prog.identity("sq", P.lin_const({(2,): 1.0}), [("sos", "sigma", [(1,)], {(0,): 1.0})])
    assert prog.solve({g: 1.0}, backend=backend).status == "unbounded"


@pytest.mark.parametrize("backend", SP.BACKENDS)
def test_solver_failure_is_a_status_never_an_exception(backend):
    prog = SP.SOSProgram(["x"])
    (g,) = prog.free("g", 1)
    prog.identity("nan", P.lin_add(P.lin_const({(2,): math.nan}), {(0,): {g: -1.0}}),
                  [("sos", "sigma", [(0,), (1,)], {(0,): 1.0})])
    sol = prog.solve({g: -1.0}, backend=backend)
    assert sol.status.startswith("solver_error") and sol.values == {}
    with pytest.raises(ValueError, match="backend"):
        prog.solve(backend="scs")
    with pytest.raises(ValueError, match="solver must be 'CLARABEL'"):
        prog.solve(solver="SCS")


def _no_ff_program(rate, **kw):
    data = polar_polynomial_data(5.0, 5.0, 0.0)
    return sos._build_program(data.F, data.G, 1.0, rate, p_degree=4, **kw)


def test_both_backends_give_the_same_no_ff_optimum(nf_result):
    # the same equality system through cvxpy's canonical form and straight to Clarabel: two
    # interior-point runs stopping within Clarabel's gap and feasibility tolerances (1e-8,
    # relative) of the same optimum. beta is O(1) and its sensitivity to residuals of 1e-8 is
    # the dual multipliers' size (O(10) here), so 1e-6 relative is a bound with headroom; a
    # wrong svec scaling changes the feasible set and beta by far more (mutation-checked: no
    # sqrt 2 moves beta by > 1e-3).
    rate = nf_result.certificate.rate
    built = _no_ff_program(rate)
    a = built.program.solve(built.objective, backend="clarabel")
    b = built.program.solve(built.objective, backend="cvxpy")
    assert a.status == b.status == "optimal"
    assert a.values[built.beta] == pytest.approx(b.values[built.beta], rel=1e-6)
    assert a.n_equalities == b.n_equalities and a.gram_sizes == b.gram_sizes
    for ident in a.identities:
        # the Gram matrices read back from Clarabel's svec reproduce every identity
        assert _identity_residual(ident) <= 1e-6, ident.name
    # and the whole search agrees: same rate, same beta, both proved
    c = result_for(5.0, 5.0, backend="cvxpy")
    assert c.proof.status == nf_result.proof.status == PASS
    assert c.certificate.rate == nf_result.certificate.rate
    assert c.certificate.beta_unit == pytest.approx(nf_result.certificate.beta_unit, rel=1e-6)


def test_clarabel_proposal_passes_the_interval_proof(nf_result):
    data = polar_polynomial_data(5.0, 5.0, 0.0)
    prop = sos.solve_ultimate_bound(data.F, data.G, 1.0, nf_result.certificate.rate)
    assert prop.solver_status == "optimal"
    problem = TrackingProblem(5.0, 5.0, "none", 1.0)
    proof = prove(problem, prop.certificate(problem))
    assert proof.status == PASS, proof.message
    assert proof.d >= prop.beta


def test_c2_multiplier_of_degree_4_loses_nothing(nf_result):
    # (C2) has degree 2 half + 2 = 6, so mu2 (s^2 + c^2 - 1) can use mu2 of degree 4 only:
    # a higher top part of mu2 times s^2 + c^2 is a top-degree term nothing else cancels. The
    # old degree 6 must give the same beta (both to Clarabel's 1e-8 tolerances; 1e-6 as above)
    # with its extra coefficients at zero, on a larger program
    rate = nf_result.certificate.rate
    new, old = _no_ff_program(rate), _no_ff_program(rate, c2_multiplier_degree=6)
    a = new.program.solve(new.objective)
    b = old.program.solve(old.objective)
    assert a.status == b.status == "optimal"
    assert a.values[new.beta] == pytest.approx(b.values[old.beta], rel=1e-6)
    assert new.program.n_free < old.program.n_free and a.n_equalities < b.n_equalities
    (mu2,) = [mu for ident in b.identities if ident.name == "C2_input"
              for name, mu, _ in ident.free if name == "mu2"]
    top = max(abs(v) for v in mu2.values())
    # coefficients the identity forces to 0, solved to ~1e-8 relative residuals
    assert max(abs(v) for m, v in mu2.items() if sum(m) > 4) <= 1e-6 * max(top, 1.0)
    (mu2_new,) = [mu for ident in a.identities if ident.name == "C2_input"
                  for name, mu, _ in ident.free if name == "mu2"]
    assert max(sum(m) for m in mu2_new) == 4


def test_no_feedforward_is_sound_against_the_adversary(nf_result):
    assert nf_result.proof.status == PASS, nf_result.message
    d = nf_result.certificate.beta_unit
    worst, _ = bounds.worst_circle(1.0, 5.0, 5.0, False)
    run = adversary.fast_run(dataclasses.replace(DEFAULT.tracking, feedforward="none"),
                             "adversary", 1.0, 0.8603, duration=20.0)
    assert run.limsup_rho() == pytest.approx(worst, rel=1e-3)
    passing = adversary.passthrough_run(dataclasses.replace(DEFAULT.tracking,
                                                            feedforward="none"), 1.0)
    assert d >= max(worst, passing["limsup_rho"])    # never below what a target achieves
    assert d / worst < 2.0


def test_compiled_rate_family_matches_fresh_programs():
    # the search solves one AffineSOSFamily; a fresh program per rate is the reference
    a = result_for(4.0, 6.0, rates=4)
    b = result_for(4.0, 6.0, rates=4, compile_once=False)
    assert a.proof.status == b.proof.status == PASS
    assert a.certificate.rate == b.certificate.rate
    # same program, same solver: the interior point iterates agree to solver precision
    assert a.certificate.beta_unit == pytest.approx(b.certificate.beta_unit, rel=1e-6)


def test_one_unit_certificate_proves_every_W(nf_result):
    # rho -> lam rho, u -> lam u maps solutions to solutions: the W = 1 certificate proves
    # d(W) = W d(1), and the proof for the problem at W scales it (rounded up)
    for W in (0.0, 2.5, 1e3):
        pr = prove(TrackingProblem(5.0, 5.0, "none", W), nf_result.certificate)
        assert pr.status == PASS
        assert pr.d == pytest.approx(W * nf_result.certificate.beta_unit, rel=1e-15)
        assert pr.d >= W * nf_result.certificate.beta_unit


def test_badly_scaled_gains():
    r = result_for(40.0, 0.5)
    assert r.proof is not None and r.proof.status == PASS, r.message
    assert r.certificate.beta_unit >= 1.0 / 0.5


@pytest.mark.parametrize("k,g", [(8.0, 3.0), (3.0, 4.0)])
def test_no_feedforward_soundness_on_other_gains(k, g):
    r = result_for(k, g)
    tr = dataclasses.replace(DEFAULT.tracking, k=k, gamma=g, feedforward="none")
    worst = adversary.worst_case_search(tr, 1.0, n_circles=4)
    assert worst.limsup_rho >= bounds.worst_circle(1.0, k, g, False)[0] * (1 - STEADY_RTOL)
    if r.proof is not None and r.proof.status == PASS:
        assert r.certificate.beta_unit >= worst.limsup_rho
    else:
        assert r.certificate is None


def test_rate_above_gamma_is_infeasible():
    # C1 at dphi = 0: -(p (-gamma) + lam p) >= eps needs lam < gamma
    data = polar_polynomial_data(5.0, 5.0, 0.0)
    prop = sos.solve_ultimate_bound(data.F, data.G, 1.0, 6.0)
    assert prop.solver_status in ("infeasible", "infeasible_inaccurate")
    assert prop.beta is None


def test_no_certificate_when_no_bound_exists():
    # small k without feed-forward: the heading cannot keep up; no optimal solution or no
    # proof, never a pass
    r = result_for(0.25, 5.0)
    assert r.certificate is None and r.proof is None
