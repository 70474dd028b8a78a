"""Formation equilibria of (eq. 10) against independent computations.

References: the whole-swarm CasADi Functions ``n_robot_force`` / ``n_robot_energy`` (a different
graph from the mapped pair terms), CasADi's own symbolic Hessian of that energy, central
differences, the closed forms of ``proofs/formation.md`` (N = 2: A(s) = 1/(4 alpha1), N = 3:
A(s) = 1/(6 alpha1), alpha1 -> inf: r* of ``proofs/theorem1.md``), and scipy's L-BFGS-B on an
energy typed out in numpy here.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from cno_analysis.formation import closed_forms as cf
from cno_analysis.formation import equilibrium as E
from cno_analysis.formation import phi
from cno_analysis.model import numeric as num
from cno_analysis.model import symbolic as sym
from cno_analysis.params import DEFAULT, PotentialParams

# --- tolerances (one place) -------------------------------------------------------------
#: Same formula evaluated by two CasADi graphs: rounding only (terms O(10), N <= 8).
SAME_FORMULA_ATOL = 1e-12
#: Central differences with h = 1e-6 on Hessian entries O(10-100): truncation ~h^2 |u''''|
#: ~1e-9 and cancellation ~eps/h ~1e-10; 1e-6 absolute leaves margin.
FD_ATOL = 1e-6
#: Spacing of a converged equilibrium vs a closed-form root (brentq to ~1e-15): the solver's
#: position error is residual / stiffness <= 1e-6 * 1 / 2 ~ 1e-7 in the worst case allowed by
#: GRAD_RTOL; observed ~1e-13.
CLOSED_FORM_ATOL = 1e-7
#: Two solvers stopping at residuals g1, g2 near a minimum whose smallest (non-symmetry)
#: curvature is lambda_min agree in positions to ~(g1 + g2) / lambda_min; the test uses
#: LBFGS_FACTOR times that bound (soft modes make it ~1e-5 for the scalable set at N = 9).
LBFGS_FACTOR = 10.0

FIG5 = DEFAULT.potential
NO_CUTOFF = dataclasses.replace(FIG5, sensing_distance=math.inf)
#: An H-stable set (c_r l_r = 1.5 >= c_a l_a = 1; proofs/scalability.md) with a cut-off far in
#: the attractive tail (force at s_d = 6 is 12 e^{-36} ~ 3e-15).
SCALABLE = PotentialParams(c_a=1.0, l_a=1.0, c_r=3.0, l_r=0.5, sensing_distance=6.0)


def rand_positions(n, seed, scale=0.6):
    return np.random.default_rng(seed).normal(scale=scale, size=(n, 2))


# --- Phi, gradient, Hessian --------------------------------------------------------------

@pytest.mark.parametrize("alpha1", [0.5, math.inf])
def test_gradient_is_the_rest_condition_of_eq10(alpha1):
    """grad_i Phi = (P_i - P_r)/alpha1 - F_i with F_i from the whole-swarm Function (eq. 7)."""
    P = rand_positions(7, 1, scale=1.2)   # some pairs beyond s_d = 2
    ref = np.array([0.3, -0.2])
    t = E.phi_terms(P, FIG5, alpha1, ref)
    F = num.n_robot_force(P, FIG5)
    pull = 0.0 if math.isinf(alpha1) else 1.0 / alpha1
    np.testing.assert_allclose(t.gradient.reshape(-1, 2), pull * (P - ref) - F,
                               atol=SAME_FORMULA_ATOL)
    assert t.interaction == pytest.approx(num.n_robot_energy(P, FIG5), abs=SAME_FORMULA_ATOL)


def test_hessian_three_ways():
    """Assembled Hessian = CasADi's symbolic Hessian of n_robot_energy = central differences."""
    n = 5
    P = rand_positions(n, 2)
    t = E.phi_terms(P, FIG5, 0.5, sparse=False)
    # CasADi's own Hessian of the whole-swarm energy graph, plus the pull's I/alpha1.
    X = ca.SX.sym("X", 2, n)
    e = sym.n_robot_energy(n)(X, num.theta(FIG5), FIG5.sensing_distance)
    x = ca.vec(X)
    Hs = ca.Function("h", [X], [ca.hessian(e, x)[0]])
    H_cas = np.asarray(Hs(P.T)) + 2.0 * np.eye(2 * n)
    np.testing.assert_allclose(t.hessian, H_cas, atol=SAME_FORMULA_ATOL)
    h = 1e-6
    H_fd = np.zeros((2 * n, 2 * n))
    for k in range(2 * n):
        e_k = np.zeros(2 * n)
        e_k[k] = h
        gp = E.phi_terms((P.ravel() + e_k).reshape(n, 2), FIG5, 0.5, hessian=False).gradient
        gm = E.phi_terms((P.ravel() - e_k).reshape(n, 2), FIG5, 0.5, hessian=False).gradient
        H_fd[:, k] = (gp - gm) / (2 * h)
    np.testing.assert_allclose(t.hessian, H_fd, atol=FD_ATOL)
    np.testing.assert_allclose(t.hessian, t.hessian.T, atol=0)


def test_sparse_and_dense_hessian_agree():
    P = rand_positions(80, 3, scale=3.0)   # spread: many pairs beyond s_d
    ts = E.phi_terms(P, FIG5, 0.5, sparse=True)
    td = E.phi_terms(P, FIG5, 0.5, sparse=False)
    assert ts.n_pairs < 80 * 79 / 2
    np.testing.assert_allclose(ts.hessian.toarray(), td.hessian, atol=SAME_FORMULA_ATOL)


def test_sensed_pairs_use_the_strict_cutoff():
    """|d| < s_d is sensed, |d| = s_d is not (cno_analysis.model.symbolic.sensed)."""
    P = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.999]])
    i, j = E.sensed_pairs(P, 2.0)
    assert sorted(zip(i.tolist(), j.tolist())) == [(0, 2)]


# --- closed forms ------------------------------------------------------------------------

@pytest.mark.parametrize("alpha1", [0.2, 0.5, 2.0])
def test_two_robots_match_A_equals_one_over_four_alpha1(alpha1):
    eq = E.solve_equilibrium(FIG5, 2, alpha1)
    s = cf.n2_spacing(FIG5, alpha1)
    assert eq.success, eq.message
    assert eq.spacing.min_spacing == pytest.approx(s, abs=CLOSED_FORM_ATOL)
    # the defining equation of the closed form, and symmetry about P_r = 0
    assert cf.A(s, FIG5) == pytest.approx(1 / (4 * alpha1), rel=1e-12)
    np.testing.assert_allclose(eq.positions.mean(axis=0), 0.0, atol=CLOSED_FORM_ATOL)


@pytest.mark.parametrize("alpha1", [0.3, 0.5, 2.0])
def test_three_robots_equilateral_A_equals_one_over_six_alpha1(alpha1):
    eq = E.solve_equilibrium(FIG5, 3, alpha1)
    s = cf.n3_spacing(FIG5, alpha1)
    d = np.linalg.norm(eq.positions[:, None] - eq.positions[None], axis=-1)[np.triu_indices(3, 1)]
    assert eq.success, eq.message
    np.testing.assert_allclose(d, s, atol=CLOSED_FORM_ATOL)
    assert cf.A(s, FIG5) == pytest.approx(1 / (6 * alpha1), rel=1e-12)


def test_pure_potential_limit_is_the_pair_spacing():
    """alpha1 -> inf: N = 2 and N = 3 sit at r* (closed form, proofs/theorem1.md)."""
    r_star = cf.pair_spacing_limit(FIG5)
    assert r_star == pytest.approx(0.5058090431, abs=1e-9)  # sqrt(0.1 ln 10 / 0.9)
    for n in (2, 3):
        eq = E.solve_equilibrium(FIG5, n, math.inf)
        d = np.linalg.norm(eq.positions[:, None] - eq.positions[None], axis=-1)
        np.testing.assert_allclose(d[np.triu_indices(n, 1)], r_star, atol=CLOSED_FORM_ATOL)
    # and the N = 2 spacing tends to r* as alpha1 grows
    gaps = [r_star - cf.n2_spacing(FIG5, a) for a in (1.0, 10.0, 100.0)]
    assert gaps[0] > gaps[1] > gaps[2] > 0


# --- spectrum ----------------------------------------------------------------------------

def test_pure_potential_has_exactly_three_zero_modes():
    eq = E.solve_equilibrium(SCALABLE, 12, math.inf, spectrum=False)
    assert eq.success, eq.message
    t = E.phi_terms(eq.positions, SCALABLE, math.inf, sparse=False)
    ev = np.linalg.eigvalsh(t.hessian)
    zero = np.abs(ev) <= E.ZERO_EIG_RTOL * np.abs(ev).max() * 1e3
    assert zero.sum() == 3       # raw Hessian: two translations and one rotation
    spec = E.hessian_spectrum(eq.positions, SCALABLE, math.inf)
    assert (spec.projected, spec.negative, spec.zero) == (3, 0, 0)
    assert spec.positive == 2 * 12 - 3
    assert spec.symmetry_residual < 1e-6


def test_pull_leaves_one_zero_mode_rotation_about_the_reference():
    """The pull |P_i - P_r|^2/(2 alpha1) is isotropic: rotation about P_r stays a zero mode."""
    ref = (0.4, -0.1)
    eq = E.solve_equilibrium(SCALABLE, 6, 0.5, ref)
    t = E.phi_terms(eq.positions, SCALABLE, 0.5, ref, sparse=False)
    ev = np.linalg.eigvalsh(t.hessian)
    assert np.sum(np.abs(ev) < 1e-6 * np.abs(ev).max()) == 1
    c = eq.positions - np.array(ref)
    rot = np.column_stack([-c[:, 1], c[:, 0]]).ravel()
    assert np.linalg.norm(t.hessian @ rot) / np.linalg.norm(rot) < 1e-6
    assert eq.spectrum.projected == 1 and eq.stable


def test_saddle_is_reported_and_escaped():
    """Three robots on a line through P_r are a stationary point of Phi (the symmetry keeps
    every force on the line) but a saddle: the spectrum shows it, and the multi-start search
    pushes off it along the negative eigenvector to the equilateral minimum (closed form)."""
    s = 0.45
    line = np.array([[-s, 0.0], [0.0, 0.0], [s, 0.0]])
    for _ in range(50):  # Newton on the x-components only, which stay on the line
        t = E.phi_terms(line, FIG5, 0.5, sparse=False)
        idx = [0, 2, 4]
        line[:, 0] -= np.linalg.solve(t.hessian[np.ix_(idx, idx)], t.gradient[idx])
    t = E.phi_terms(line, FIG5, 0.5, hessian=False)
    assert np.max(np.abs(t.gradient)) < 1e-10
    stuck = E.minimize_phi(line, FIG5, 0.5)      # a local method started on the saddle stays
    assert stuck.success
    assert E.hessian_spectrum(stuck.positions, FIG5, 0.5).negative >= 1
    eq = E.solve_equilibrium(FIG5, 3, 0.5, starts=[line])
    assert eq.stable and eq.phi < t.value - 1e-6
    d = np.linalg.norm(eq.positions[:, None] - eq.positions[None], axis=-1)[np.triu_indices(3, 1)]
    np.testing.assert_allclose(d, cf.n3_spacing(FIG5, 0.5), atol=CLOSED_FORM_ATOL)


# --- the solver against scipy on an independently typed energy --------------------------

def phi_numpy(x, alpha1, pot):
    """Phi with the potential typed by hand (no cut-off), the independent reference."""
    P = x.reshape(-1, 2)
    d = P[:, None] - P[None]
    r2 = np.einsum("ijk,ijk->ij", d, d)
    u = pot.c_r * np.exp(-r2 / pot.l_r) - pot.c_a * np.exp(-r2 / pot.l_a)
    np.fill_diagonal(u, 0.0)
    w = 2 * (pot.c_r / pot.l_r * np.exp(-r2 / pot.l_r) - pot.c_a / pot.l_a * np.exp(-r2 / pot.l_a))
    np.fill_diagonal(w, 0.0)
    grad = -np.einsum("ij,ijk->ik", w, d) + P / alpha1
    return 0.5 * u.sum() + 0.5 * np.sum(P * P) / alpha1, grad.ravel()


@pytest.mark.parametrize("pot,n", [(NO_CUTOFF, 7), (dataclasses.replace(SCALABLE, sensing_distance=math.inf), 9)])
def test_minimum_matches_scipy_lbfgs(pot, n):
    start = rand_positions(n, 5)
    mine = E.minimize_phi(start, pot, 0.5)
    ref = minimize(phi_numpy, start.ravel(), args=(0.5, pot), jac=True, method="L-BFGS-B",
                   options={"gtol": 1e-12, "ftol": 1e-15, "maxiter": 20000})
    assert mine.success, mine.message
    assert mine.phi == pytest.approx(ref.fun, abs=1e-9)
    d_m = np.sort(np.linalg.norm(mine.positions[:, None] - mine.positions[None], axis=-1).ravel())
    Pr = ref.x.reshape(-1, 2)
    d_r = np.sort(np.linalg.norm(Pr[:, None] - Pr[None], axis=-1).ravel())
    g_ref = float(np.max(np.abs(phi_numpy(ref.x, 0.5, pot)[1])))
    lam = E.hessian_spectrum(mine.positions, pot, 0.5).min_eigenvalue
    assert lam > 0
    bound = LBFGS_FACTOR * 2 * (mine.residual + g_ref) * math.sqrt(2 * n) / lam
    np.testing.assert_allclose(d_m, d_r, atol=max(bound, 1e-9))


def test_residual_is_recomputed_and_decides_status():
    eq = E.solve_equilibrium(FIG5, 20, 0.5)
    t = E.phi_terms(eq.positions, FIG5, 0.5, hessian=False)
    assert eq.residual == pytest.approx(float(np.max(np.abs(t.gradient))), abs=0)
    assert eq.success and eq.residual <= eq.tolerance
    # an iteration budget of 1 cannot converge: the status says so
    bad = E.minimize_phi(rand_positions(20, 0), FIG5, 0.5, max_iter=1)
    if bad.residual > bad.tolerance:
        assert bad.status == E.NOT_CONVERGED


# --- invariances (hypothesis) ------------------------------------------------------------

@settings(max_examples=25)
@given(seed=st.integers(0, 10_000), angle=st.floats(-math.pi, math.pi),
       shift=st.tuples(st.floats(-3, 3), st.floats(-3, 3)))
def test_invariances_of_phi(seed, angle, shift):
    """Pure potential: Phi invariant under permutation, translation, rotation; net internal
    force zero. With the pull: invariant under rotation about P_r."""
    P = rand_positions(6, seed)
    R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    perm = np.random.default_rng(seed).permutation(6)
    base = E.phi_terms(P, NO_CUTOFF, math.inf, hessian=False)
    moved = E.phi_terms((P @ R.T + np.array(shift))[perm], NO_CUTOFF, math.inf, hessian=False)
    assert moved.value == pytest.approx(base.value, abs=1e-11)
    np.testing.assert_allclose(base.gradient.reshape(-1, 2).sum(axis=0), 0.0, atol=1e-11)
    ref = np.array(shift)
    a = E.phi_terms(P + ref, NO_CUTOFF, 0.5, ref, hessian=False)
    b = E.phi_terms(P @ R.T + ref, NO_CUTOFF, 0.5, ref, hessian=False)
    assert a.value == pytest.approx(b.value, abs=1e-10)


# --- statistics and cut-off --------------------------------------------------------------

def test_spacing_stats_by_hand():
    P = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 3.0]])
    s = E.spacing_stats(P)
    assert s.min_spacing == 1.0
    np.testing.assert_allclose(s.nearest, [1.0, 1.0, 3.0])
    assert s.mean_nearest_spacing == pytest.approx(5.0 / 3.0)
    assert s.median_nearest_spacing == 1.0


def test_cutoff_pairs_report_the_force_jump():
    """A pair at 0.97 s_d is reported with |f| from (eq. 7), here typed by hand."""
    r = 0.97 * FIG5.sensing_distance
    P = np.array([[0.0, 0.0], [r, 0.0], [-0.5, 0.0]])
    pairs = E.cutoff_pairs(P, FIG5)
    assert [(c.i, c.j) for c in pairs] == [(0, 1)]
    c = FIG5
    f = abs(2 * r * (c.c_r / c.l_r * math.exp(-r * r / c.l_r) - c.c_a / c.l_a * math.exp(-r * r / c.l_a)))
    assert pairs[0].force_jump == pytest.approx(f, rel=1e-12)
    assert pairs[0].sensed
    assert E.cutoff_pairs(P, NO_CUTOFF) == []


#: H-stable (c_r l_r = 0.5 >= c_a l_a = 0.2) and short-ranged: at N = 300 the formation spans
#: more than s_d, so only ~1/3 of the pairs are sensed and the Hessian is assembled sparse
#: (sparse below half of the pairs, see phi_terms).
SHORT_RANGE = PotentialParams(c_a=1.0, l_a=0.2, c_r=10.0, l_r=0.05, sensing_distance=2.0)


def test_sparse_path_converges():
    eq = E.solve_equilibrium(SHORT_RANGE, 300, 0.5, n_starts=1, spectrum=False)
    assert eq.success, eq.message
    t = E.phi_terms(eq.positions, SHORT_RANGE, 0.5)
    assert t.n_pairs < 300 * 299 / 2 / 2
    assert hasattr(t.hessian, "tocsr")
    assert eq.residual <= eq.tolerance


# --- the compiled pair terms against the mapped CasADi Functions ---------------------------

#: C generated by CasADi from the same Function vs CasADi's virtual machine: the same
#: operations in the same order, so rounding only (observed: bitwise equal).
COMPILED_RTOL = 1e-12


@pytest.mark.parametrize("pot", [FIG5, SHORT_RANGE, SCALABLE])
def test_compiled_pair_terms_match_mapped_casadi(pot):
    rng = np.random.default_rng(11)
    d = np.vstack([rng.normal(scale=0.7, size=(500, 2)), [[0.0, 0.0], [1e-9, -2e-9], [3.0, 4.0]]])
    th = num.theta(pot)
    uc, fc, jc = phi.eval_pairs(d, th, "compiled")
    um, fm, jm = phi.eval_pairs(d, th, "casadi")
    np.testing.assert_allclose(uc, um, rtol=COMPILED_RTOL, atol=0)
    scale_f = np.abs(fm).max()
    np.testing.assert_allclose(fc, fm, rtol=COMPILED_RTOL, atol=COMPILED_RTOL * scale_f)
    np.testing.assert_allclose(jc, jm, rtol=COMPILED_RTOL, atol=COMPILED_RTOL * np.abs(jm).max())
    # and against the model's own Function, called directly
    u1 = float(E.pair_terms()(d[7], th)[0])
    assert uc[7] == pytest.approx(u1, rel=COMPILED_RTOL)


@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("alpha1", [0.5, math.inf])
def test_compiled_phi_terms_match_mapped_casadi(sparse, alpha1):
    """Phi, grad Phi, the force scale and the Hessian (dense and CSR, assembled in C) equal
    those of the mapped CasADi Functions scattered by numpy, with the cut-off active."""
    P = rand_positions(120, 4, scale=2.5)          # N > 64: the k-d tree candidate path
    ref = (0.2, -0.1)
    a = E.phi_terms(P, FIG5, alpha1, ref, sparse=sparse, backend="compiled")
    b = E.phi_terms(P, FIG5, alpha1, ref, sparse=sparse, backend="casadi")
    assert 0 < a.n_pairs == b.n_pairs < 120 * 119 / 2
    assert a.value == pytest.approx(b.value, rel=COMPILED_RTOL)
    gs = np.abs(b.gradient).max()
    np.testing.assert_allclose(a.gradient, b.gradient, rtol=COMPILED_RTOL, atol=COMPILED_RTOL * gs)
    assert a.force_scale == pytest.approx(b.force_scale, rel=COMPILED_RTOL)
    Ha = a.hessian.toarray() if sparse else a.hessian
    Hb = b.hessian.toarray() if sparse else b.hessian
    assert sp_is(a.hessian) == sparse
    np.testing.assert_allclose(Ha, Hb, rtol=COMPILED_RTOL, atol=COMPILED_RTOL * np.abs(Hb).max())
    if sparse:
        assert a.hessian.has_sorted_indices
        a.hessian.check_format(full_check=True)
    # a frozen pair set is used as given (no sensing)
    fz = E.sensed_pairs(P, FIG5.sensing_distance)
    c = E.phi_terms(P, FIG5, alpha1, ref, pairs=fz, hessian=False, backend="compiled")
    assert c.value == pytest.approx(b.value, rel=COMPILED_RTOL)


def sp_is(H):
    return hasattr(H, "tocsr")


def test_newton_and_trust_region_reach_the_same_minimum():
    """The default Newton solver and the earlier trust-krylov path (mapped CasADi Functions)
    converge to the same N = 30 equilibrium of the H-stable short-range set from one start."""
    start = E.initial_configurations(30, SHORT_RANGE, 1, 3)[0]
    new = E.minimize_phi(start, SHORT_RANGE, 0.5)
    old = E.minimize_phi(start, SHORT_RANGE, 0.5, method="trust-krylov", backend="casadi")
    assert new.success and old.success, (new.message, old.message)
    assert new.method == "newton"
    assert new.phi == pytest.approx(old.phi, rel=1e-10)
    np.testing.assert_allclose(np.sort(E.spacing_stats(new.positions).nearest),
                               np.sort(E.spacing_stats(old.positions).nearest), atol=1e-6)


def test_sparse_factorisation_path(monkeypatch):
    """Above DENSE_FACTOR_MAX unknowns the Newton systems go through SuperLU with diagonal
    pivots: it solves (H + tau I) x = b like the dense Cholesky, and refuses an indefinite H."""
    P = rand_positions(120, 6, scale=3.0)
    t = E.phi_terms(P, SHORT_RANGE, 0.5, sparse=True)
    H = t.hessian
    tau = 1.0 + float(np.abs(H).sum(axis=1).max())        # Gershgorin: H + tau I is SPD
    b = np.random.default_rng(1).normal(size=H.shape[0])
    from cno_analysis.formation import spectrum as spm

    dense = spm.cholesky_solver(H.toarray(), tau)
    monkeypatch.setattr(spm, "DENSE_FACTOR_MAX", 0)
    sparse = spm.cholesky_solver(H, tau)
    assert dense is not None and sparse is not None
    np.testing.assert_allclose(sparse(b), dense(b), rtol=1e-10, atol=1e-14)
    assert spm.cholesky_solver(H, -tau) is None                     # negative definite: refused


def test_blas_thread_limit_is_restored():
    from cno_analysis import _blas
    controls = _blas._controls()
    before = [get() for get, _ in controls]
    with _blas.limited(1):
        assert all(get() == 1 for get, _ in controls)
    assert [get() for get, _ in controls] == before


def test_a_solve_validates_its_potential_at_the_entries_only(monkeypatch):
    """The inner loops evaluate Phi unchecked (evaluate_phi); the potential is checked at the
    public entries (solve_equilibrium, minimize_phi per start, the spectrum), not per evaluation."""
    from cno_analysis.formation import phi as phm

    calls = []
    real = phm.require_section
    monkeypatch.setattr(phm, "require_section", lambda v, s: calls.append(s) or real(v, s))
    E.solve_equilibrium(DEFAULT.potential, 6, 0.5, (0.0, 0.0))
    assert len(calls) <= 4, len(calls)        # was one per evaluation of Phi (510 here)


def test_phi_terms_still_refuses_a_whole_parameter_set():
    from cno_analysis.errors import ParameterError
    from cno_analysis.formation.phi import phi_terms

    with pytest.raises(ParameterError):
        phi_terms([[0.0, 0.0], [0.5, 0.0]], DEFAULT)
