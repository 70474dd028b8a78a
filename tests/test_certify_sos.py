"""SOS certificates of the ultimate bound (certify/sos.py) and their solver-free re-check.

Ladder (STYLE.md, after Drake's SOS tests): an analytic case (exact feed-forward: the cascade's
closed form W / (gamma c0^2)), a scaled one (W), a badly scaled one, a degenerate one (W = 0),
a hard one (no feed-forward against the adversary), problems built to be infeasible, and
tampered certificates. Pinned solver: Clarabel (SOSProgram.solve default).
"""

import copy
import dataclasses
import math

import numpy as np
import pytest

from cno_analysis.certify import polynomial as P
from cno_analysis.certify import sos, validate
from cno_analysis.params import DEFAULT
from cno_analysis.status import INCONCLUSIVE, PASS
from cno_analysis.tracking import adversary, bounds
from cno_analysis.tracking.error_dynamics import polar_polynomial_data
from cno_analysis.tracking.tolerances import MARGIN, SCALING_RTOL, STEADY_RTOL


def cert_for(k, g, ff, W=1.0):
    data = polar_polynomial_data(k, g, ff)
    return sos.certify_ultimate_bound(data.F, data.G, W, k, g, feedforward=ff)


@pytest.fixture(scope="module")
def ff_cert():
    cert_for(5.0, 5.0, 1.0)  # warm up cvxpy's import and canonicalisation caches
    return cert_for(5.0, 5.0, 1.0)


@pytest.fixture(scope="module")
def nf_cert():
    return cert_for(5.0, 5.0, 0.0)


def test_small_program_with_known_optimum():
    # max g s.t. x^4 - 3 x^2 + 2 - g is SOS: min over x of x^4 - 3x^2 + 2 is -1/4 at x^2 = 3/2
    prog = P.SOSProgram(["x"])
    (g,) = prog.free("g", 1)
    target = P.lin_add(P.lin_const({(4,): 1.0, (2,): -3.0, (0,): 2.0}), {(0,): {g: -1.0}})
    prog.identity("quartic", target, [("sos", "sigma", [(0,), (1,), (2,)], {(0,): 1.0})])
    sol = prog.solve({g: -1.0})
    assert sol.status == "optimal"
    assert sol.values[g] == pytest.approx(-0.25, abs=1e-6)


def test_infeasible_small_program_is_reported():
    # x^2 - 1 is not SOS (negative at 0)
    prog = P.SOSProgram(["x"])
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


def test_exact_feedforward_matches_the_cascade_closed_form(ff_cert):
    # Analytic rung: on c >= c0 the best V = rho gives d = W / (gamma c0^2); the solver's
    # margins (MARGIN) and the rate search cost a little above it.
    assert ff_cert.status == PASS, ff_cert.message
    c0 = math.cos(0.1)
    ref = 1.0 / (5.0 * c0 ** 2)
    assert ref <= ff_cert.d <= ref * (1 + 10 * MARGIN + 0.01)
    assert ff_cert.d <= 1.1 * bounds.exact_feedforward_bound(1.0, 5.0)[0]   # issue 5: 10 %
    assert ff_cert.delta == 0.0


def test_no_feedforward_is_sound_against_the_adversary(nf_cert):
    assert nf_cert.status == PASS, nf_cert.message
    worst, _ = bounds.worst_circle(1.0, 5.0, 5.0, False)
    run = adversary.fast_run(dataclasses.replace(DEFAULT.tracking, feedforward="none"),
                             "adversary", 1.0, 0.8603, duration=20.0)
    assert run.limsup_rho() == pytest.approx(worst, rel=1e-3)
    assert nf_cert.d >= worst          # never below what a target achieves: soundness
    assert nf_cert.d / worst < 2.0     # issue 5's aim
    assert nf_cert.delta == math.pi    # no heading bound is claimed


@pytest.mark.parametrize("ff", [1.0, 0.0])
def test_compiled_rate_family_matches_fresh_programs(ff):
    # the search solves one AffineSOSFamily; a fresh program per rate is the reference
    data = polar_polynomial_data(4.0, 6.0, ff)
    kw = dict(feedforward=ff, rates=4)
    a = sos.certify_ultimate_bound(data.F, data.G, 1.0, 4.0, 6.0, **kw)
    b = sos.certify_ultimate_bound(data.F, data.G, 1.0, 4.0, 6.0, compile_once=False, **kw)
    assert a.status == b.status == PASS
    assert a.rate == b.rate
    # same program, same solver: the interior point iterates agree to solver precision
    assert a.d == pytest.approx(b.d, rel=1e-6)


def test_affine_family_reproduces_direct_solves_and_rejects_non_affine_data():
    # max g s.t. x^4 - t x^2 + 2 - g is SOS: data affine in t; the optimum is 2 - t^2/4 (t > 0)
    def build(t, power=1):
        prog = P.SOSProgram(["x"])
        (g,) = prog.free("g", 1)
        target = P.lin_add(P.lin_const({(4,): 1.0, (2,): -t ** power, (0,): 2.0}),
                           {(0,): {g: -1.0}})
        prog.identity("quartic", target, [("sos", "sigma", [(0,), (1,), (2,)], {(0,): 1.0})])
        return prog

    fam = P.AffineSOSFamily(build, 1.0, 2.0, objective={("f", 0): -1.0})
    for t in (0.5, 3.0, 4.0):
        sol = fam.solve(t)
        direct = build(t).solve({("f", 0): -1.0})
        assert sol.status == direct.status == "optimal"
        assert sol.values[("f", 0)] == pytest.approx(2 - t * t / 4, abs=1e-6)
        assert sol.values[("f", 0)] == pytest.approx(direct.values[("f", 0)], abs=1e-7)
        # the numbers read back belong to build(t)'s identities
        assert sol.identities[0].target[(2,)] == pytest.approx(-t)
    fam2 = P.AffineSOSFamily(lambda t: build(t, power=2), 1.0, 2.0, objective={("f", 0): -1.0})
    with pytest.raises(ValueError, match="not affine"):
        fam2.solve(3.0)


def test_bound_scales_linearly_with_W(nf_cert):
    # rho -> lam rho, u -> lam u maps solutions to solutions, so d(W) = W d(1)
    c = cert_for(5.0, 5.0, 0.0, W=2.5)
    assert c.status == PASS
    assert c.d == pytest.approx(2.5 * nf_cert.d, rel=SCALING_RTOL)


def test_badly_scaled_gains():
    c = cert_for(0.5, 50.0, 1.0, W=10.0)
    assert c.status == PASS, c.message
    assert 10.0 / 50.0 <= c.d <= 1.1 * 10.0 / 50.0


def test_degenerate_static_target():
    c = cert_for(5.0, 5.0, 1.0, W=0.0)
    assert c.status == PASS, c.message
    assert 0.0 < c.d < 1e-6


@pytest.mark.parametrize("k,g", [(8.0, 3.0), (3.0, 4.0)])
def test_no_feedforward_soundness_on_other_gains(k, g):
    c = cert_for(k, g, 0.0)
    tr = dataclasses.replace(DEFAULT.tracking, k=k, gamma=g, feedforward="none")
    worst = adversary.worst_case_search(tr, 1.0, n_circles=4)
    assert worst.limsup_rho >= bounds.worst_circle(1.0, k, g, False)[0] * (1 - STEADY_RTOL)
    if c.status == PASS:
        assert c.d >= worst.limsup_rho
    else:
        assert c.status == INCONCLUSIVE and c.d is None


def test_rate_above_gamma_is_infeasible_and_inconclusive():
    # C1 needs gamma c^2 - lam >= eps on c >= c0: impossible for lam > gamma
    data = polar_polynomial_data(5.0, 5.0, 1.0)
    c = sos.solve_ultimate_bound(data.F, data.G, 1.0, 6.0, p_degree=0, c_min=math.cos(0.1),
                                 feedforward=1.0)
    assert c.solver_status in ("infeasible", "infeasible_inaccurate")
    assert validate.validate_ultimate_bound(c, k=5.0, gamma=5.0).status == INCONCLUSIVE


def test_unstable_dynamics_give_inconclusive():
    # rho' = +gamma rho c^2 + u_par: no ultimate bound exists; every rate is infeasible
    data = polar_polynomial_data(5.0, 5.0, 1.0)
    F = {m: (-v if m[0] == 1 else v) for m, v in data.F.items()}
    c = sos.certify_ultimate_bound(F, data.G, 1.0, 5.0, 5.0, feedforward=1.0, rates=4)
    assert c.status == INCONCLUSIVE and c.d is None


def test_tampered_beta_is_caught(nf_cert):
    bad = copy.deepcopy(nf_cert)
    bad.beta *= 0.7
    v = validate.validate_ultimate_bound(bad, k=5.0, gamma=5.0)
    assert v.status == INCONCLUSIVE and "C2_input" in v.message


def test_tampered_lyapunov_coefficient_is_caught(nf_cert):
    bad = copy.deepcopy(nf_cert)
    m = max(bad.p, key=lambda m: abs(bad.p[m]) if sum(m) else 0)
    bad.p[m] *= 1.05
    v = validate.validate_ultimate_bound(bad, k=5.0, gamma=5.0)
    assert v.status == INCONCLUSIVE and "algebraic" in v.message


def test_tampered_gram_matrix_is_caught(nf_cert):
    bad = copy.deepcopy(nf_cert)
    num = next(i for i in bad.identities if i.name == "C1_rate")
    name, basis, Q, g = num.sos[0]
    Q2 = Q.copy()
    Q2[0, 0] -= 0.05
    num.sos[0] = (name, basis, Q2, g)
    v = validate.validate_ultimate_bound(bad, k=5.0, gamma=5.0)
    assert v.status == INCONCLUSIVE and "C1_rate" in v.message


def test_certificate_for_wrong_dynamics_is_caught():
    # Solve with a faster rho decay than the model's: internally consistent, but the model
    # check must refuse it.
    data = polar_polynomial_data(5.0, 5.0, 1.0)
    F = {m: (2 * v if m[0] == 1 else v) for m, v in data.F.items()}
    c = sos.certify_ultimate_bound(F, data.G, 1.0, 5.0, 5.0, feedforward=1.0, rates=6)
    assert c.status == INCONCLUSIVE and "CasADi model" in c.message


def test_validation_passes_on_the_real_certificate(nf_cert):
    v = validate.validate_ultimate_bound(nf_cert, k=5.0, gamma=5.0)
    assert v.status == PASS
    for name in ("C1_rate", "C2_input", "C3_positive"):
        ev = v.evidence[f"{name}.algebraic"]
        assert ev["lower"] > 0 and ev["residual_bound"] < nf_cert.margins[name]
