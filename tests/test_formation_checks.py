"""The `formation` and `scalability` sections of `check` (docs/interface.md s. 2).

Expected verdicts come from proofs/scalability.md (Fig. 5 set: c_r l_r = 0.1 < c_a l_a = 1,
catastrophic); the spacings themselves are pinned, with an independent BFGS search behind them,
in tests/test_regression_pins.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cno_analysis.check import run_check
from cno_analysis.check import scalability_section as C
from cno_analysis.formation import equilibrium as E
from cno_analysis.formation.search import collapse_curvature
from cno_analysis import params
from cno_analysis.params import DEFAULT
from cno_analysis.status import FAIL, INCONCLUSIVE

from .strategies import potentials

SCALABLE = DEFAULT.replace(potential={"c_a": 1.0, "l_a": 0.2, "c_r": 10.0, "l_r": 0.05})


def by_name(section):
    return {c.name: c for c in section.checks}


@pytest.fixture(scope="module")
def fig5_sections():
    return C.formation_and_scalability(DEFAULT)


def test_contract_keys(fig5_sections):
    f, s = fig5_sections
    assert f.key == "formation" and s.key == "scalability"
    for k, t in [("n_robots", int), ("min_spacing", float), ("mean_nearest_spacing", float),
                 ("stable", bool), ("safe_separation", bool)]:
        assert isinstance(f.data[k], t), k
    assert isinstance(s.data["h_stable"], bool)
    assert s.data["verdict"] in ("scalable", "catastrophic")
    json.dumps(f.data), json.dumps(s.data)   # JSON-ready


def test_fig5_safe_at_20_but_catastrophic(fig5_sections):
    f, s = fig5_sections
    assert f.data["n_robots"] == 20 and f.data["safe_separation"] and f.data["stable"]
    assert by_name(f)["formation.safe_separation"].status == "pass"
    assert s.data["verdict"] == "catastrophic" and not s.data["h_stable"]
    chk = by_name(s)["scalability.h_stability"]
    assert chk.status == "fail" and "c_r l_r = 0.1 < c_a l_a = 1" in chk.detail


def test_unsafe_separation_fails_with_numbers():
    p = DEFAULT.replace(formation={"robot_radius": 0.1})    # needs 0.2 > 0.149
    f = C.formation_section(p)
    chk = by_name(f)["formation.safe_separation"]
    assert chk.status == "fail" and "0.1491" in chk.detail and "0.2" in chk.detail
    assert f.data["safe_separation"] is False


def test_scalable_set_passes():
    s = C.scalability_section(SCALABLE)
    assert s.data["verdict"] == "scalable"
    assert by_name(s)["scalability.h_stability"].status == "pass"


def test_unconverged_solve_is_inconclusive_never_pass(monkeypatch):
    real = E.solve_equilibrium

    def starved(*a, **k):
        eq = real(*a, **k)
        return E.Equilibrium(**{**eq.__dict__, "status": E.NOT_CONVERGED,
                                "message": "forced for the test"})

    monkeypatch.setattr(E, "solve_equilibrium", starved)
    f = C.formation_section(DEFAULT)
    assert [c.status for c in f.checks] == ["inconclusive"]
    s = C.scalability_section(DEFAULT)
    assert by_name(s)["scalability.curve"].status == "inconclusive"


def test_provider_is_registered():
    res = run_check(DEFAULT, providers=[("formation", C.formation_and_scalability)])
    assert set(res.sections) == {"formation", "scalability"}
    assert res.verdict == "fail"      # catastrophic


def test_collinear_saddle_fails_the_equilibrium_check():
    # three robots on a line are stationary by symmetry and a saddle (bending lowers Phi)
    from cno_analysis.formation import equilibrium as eqm
    from cno_analysis.check.formation_section import formation_section

    p = params.DEFAULT.replace(formation={"n_robots": 3})
    start = np.array([[-0.45, 0.0], [0.0, 0.0], [0.45, 0.0]])
    eq = eqm.solve_equilibrium(p.potential, 3, 0.5, (0.0, 0.0), starts=[start], max_escapes=0)
    sec = formation_section(p, eq)
    assert eq.success and eq.spectrum.negative == 1
    assert sec.data["stability"] == "saddle" and sec.data["stable"] is False
    assert {c.name: c.status for c in sec.checks}["formation.equilibrium"] == FAIL


@pytest.mark.parametrize("n, n_starts, kind", [(24, 4, "unresolved"), (24, None, "degenerate"),
                                               (30, None, "degenerate")])
def test_soft_fig5_formations_are_not_passed_as_strict_minima(n, n_starts, kind):
    # Found by an independent audit: with 4 starts the N = 24 solve stops (residual 2e-7,
    # within its tolerance) where the smallest eigenvalue is 1.4e-6, but the exact
    # equilibrium's is 6e-8, below the zero threshold; the Newton step exposes it, and the
    # default 16 starts reach that point itself (degenerate). At N = 30 the lowest minimum has a
    # flat (quartic) mode. Neither may pass formation.equilibrium or formation.closed_loop.
    from cno_analysis.check.formation_section import assess_closed_loop
    from cno_analysis.formation import equilibrium as eqm
    from cno_analysis.check.formation_section import formation_section

    p = params.DEFAULT.replace(formation={"n_robots": n})
    eq = eqm.solve_equilibrium(p.potential, n, 0.5, (0.0, 0.0), n_starts=n_starts)
    sec = formation_section(p, eq)
    check, _ = assess_closed_loop(p, sec.data)
    status = {c.name: c.status for c in sec.checks}
    # which of the two undecided kinds depends on the exact point a start ends at (the
    # diverse starts of issue 11 reach the N = 24 point itself: degenerate); neither passes
    assert sec.data["stability"] in ("unresolved", "degenerate"), sec.data["stability_evidence"]
    assert status["formation.equilibrium"] == INCONCLUSIVE
    assert check.status == INCONCLUSIVE


def test_small_swarms_find_the_unsafe_resting_formation():
    # N = 24, Fig. 5 set: the lowest-Phi minimum is safe but another stable minimum is not
    # (the spacings, and BFGS finding both, are in tests/test_regression_pins.py)
    from cno_analysis.check.formation_section import formation_section

    sec = formation_section(params.DEFAULT.replace(formation={"n_robots": 24}))
    need = 2 * params.DEFAULT.formation.robot_radius
    assert sec.data["min_spacing"] >= need > sec.data["worst_found_min_spacing"]
    assert {c.name: c.status for c in sec.checks}["formation.safe_separation"] == FAIL


def test_unconverged_formation_reports_no_spacing():
    from cno_analysis.formation import equilibrium as eqm
    from cno_analysis.check.formation_section import formation_section

    p = params.DEFAULT.replace(formation={"n_robots": 6})
    start = np.random.default_rng(0).uniform(-1, 1, (6, 2))
    import dataclasses

    eq = eqm.solve_equilibrium(p.potential, 6, 0.5, (0.0, 0.0), starts=[start])
    eq = dataclasses.replace(eq, status=eqm.NOT_CONVERGED)   # as a solve that ran out would
    sec = formation_section(p, eq)
    assert sec.data["min_spacing"] is None and sec.data["safe_separation"] is None
    assert [c.status for c in sec.checks] == [INCONCLUSIVE]


def test_lanczos_spectrum_agrees_with_the_dense_one(monkeypatch):
    # the sparse path (above DENSE_SPECTRUM_MAX unknowns) was untested: compare on N = 40.
    # The two paths diagonalise different matrices: dense the Hessian restricted to the
    # complement of the symmetry mode q (P H P), Lanczos H itself, dropping the eigenvector
    # that lies most along q. At an equilibrium solved to ||grad Phi|| ~ 1e-9, H q is not
    # exactly 0 and q mixes with the softest mode (eigenvalues ~1.5e-7 in ||H|| ~ 190), so the
    # two smallest eigenvalues differ by far more than rounding (2.8e-9 here), by an amount
    # that depends on the equilibrium the solver lands on. The tolerance is what the methods
    # guarantee, computed here from an independent diagonalisation:
    # - rounding: a backward-stable dense eigensolver is within c n eps ||H|| of the exact
    #   eigenvalues (c = 10 covers LAPACK's constants at n = 80);
    # - ARPACK stops at a residual <= tol |theta| (tol = 1e-10): the Ritz value is within that;
    # - P H P versus H: for the unit eigenvector x of P H P (x orthogonal to q) with Rayleigh
    #   quotient rho and residual r = ||H x - rho x|| as an eigenpair of H, Temple's inequality
    #   puts H's smallest eigenvalue in [rho - r^2 / (lambda_2 - rho), rho] when rho < lambda_2.
    import scipy.linalg as sla

    from cno_analysis.formation import equilibrium as eqm
    from cno_analysis.formation import spectrum as spm

    pot, a1, ref = params.DEFAULT.potential, 0.5, (0.0, 0.0)
    eq = eqm.solve_equilibrium(pot, 40, a1, ref)
    dense = eqm.hessian_spectrum(eq.positions, pot, a1, ref)
    monkeypatch.setattr(spm, "DENSE_SPECTRUM_MAX", 20)
    lanczos = eqm.hessian_spectrum(eq.positions, pot, a1, ref)
    assert lanczos.method.startswith("Lanczos") and dense.method == "dense eigvalsh"

    # the independent computation: H, an orthonormal basis Z of q's complement, eigh of Z^T H Z
    t = eqm.phi_terms(eq.positions, pot, a1, ref, sparse=False)
    H = t.hessian.toarray() if hasattr(t.hessian, "toarray") else np.asarray(t.hessian)
    q = eqm.symmetry_modes(eq.positions, a1, ref)
    assert q.shape[1] == 1                              # with the pull: the rotation about P_r
    lam = sla.eigvalsh(H)
    norm_h = float(np.max(np.abs(lam)))
    rounding = 10 * H.shape[0] * np.finfo(float).eps * norm_h
    Z = sla.null_space(q.T)
    mu, X = sla.eigh(Z.T @ H @ Z)
    x = Z @ X[:, 0]
    rho = float(x @ H @ x)
    r = float(np.linalg.norm(H @ x - rho * x))
    assert rho < lam[1]                                 # Temple's inequality applies
    temple = r * r / (lam[1] - rho)

    # dense path = the restricted operator's eigenvalues, to rounding
    assert abs(dense.min_eigenvalue - mu[0]) <= rounding
    assert abs(dense.max_eigenvalue - mu[-1]) <= rounding
    # Lanczos smallest = an eigenvalue of H (when the shift-invert search runs on the full
    # Hessian) or of the restricted operator (when it leaves the symmetry mode out), to
    # ARPACK's tolerance and rounding; which one depends on where the rotation mode's
    # eigenvalue falls, so both are accepted, and either lies in Temple's bracket
    arpack = 1e-10 * abs(lanczos.min_eigenvalue) + rounding
    of_h = np.min(np.abs(lam - lanczos.min_eigenvalue)) <= arpack
    of_restricted = abs(lanczos.min_eigenvalue - mu[0]) <= arpack
    assert of_h or of_restricted
    assert rho - temple - arpack <= lanczos.min_eigenvalue <= rho + arpack
    assert abs(lanczos.min_eigenvalue - dense.min_eigenvalue) <= temple + arpack + rounding
    # the largest: both work on the projected operator, far from q's eigenvalue (no mixing)
    assert abs(lanczos.max_eigenvalue - dense.max_eigenvalue) <= (
        1e-10 * abs(dense.max_eigenvalue) + 2 * rounding)
    assert (lanczos.negative, lanczos.zero) == (dense.negative, dense.zero)


@pytest.mark.parametrize("failure", ["no_inertia", "no_convergence"])
def test_an_undetermined_sparse_spectrum_leaves_the_stability_unresolved(monkeypatch, failure):
    import scipy.sparse.linalg as spla

    from cno_analysis.formation import spectrum as spm
    from cno_analysis.check.formation_section import formation_section

    monkeypatch.setattr(spm, "DENSE_SPECTRUM_MAX", 20)
    if failure == "no_inertia":     # LDL^T does not prove H + tau I positive definite
        monkeypatch.setattr(spm, "cholesky_solver", lambda H, tau: None)
    else:
        def stuck(*args, **kwargs):
            raise spla.ArpackNoConvergence("no convergence", np.zeros(0), np.zeros((0, 0)))
        monkeypatch.setattr(spla, "eigsh", stuck)
    p = params.DEFAULT.replace(formation={"n_robots": 40})
    sec = formation_section(p)
    assert sec.data["spectrum"] is None and sec.data["stability"] == "unresolved"
    assert {c.name: c.status for c in sec.checks}["formation.equilibrium"] == INCONCLUSIVE


@settings(max_examples=20)
@given(pot=potentials(), n=st.integers(3, 24),
       s_d=st.sampled_from([math.inf, 0.5, 1.0, 2.0, 4.0]))
def test_the_lowest_minimum_is_never_above_a_stable_collapse(pot, n, s_d):
    # All robots stacked on P_r is a rest point by symmetry. Its Hessian (closed form: the pull
    # I / alpha1 plus the complete graph's Laplacian times u''(0) = 2 (c_a / l_a - c_r / l_r))
    # has eigenvalues 1 / alpha1 and 1 / alpha1 + 2 N (c_a / l_a - c_r / l_r): a strict
    # minimum, so the lowest minimum lies at or below its Phi_c = N (N - 1) / 2 (u(0) - u(s_d)).
    # The search used to stop on its work cap before its pile start (found by an audit: a
    # lowest minimum of 167.2 against the collapse's -126.75 at N = 20).
    assume(pot.c_a / pot.l_a > pot.c_r / pot.l_r)
    p = DEFAULT.replace(potential={"c_a": pot.c_a, "l_a": pot.l_a, "c_r": pot.c_r,
                                   "l_r": pot.l_r, "sensing_distance": s_d},
                        formation={"n_robots": n})
    alpha1 = p.formation.alpha1
    curvature = 1 / alpha1 + 2 * n * (pot.c_a / pot.l_a - pot.c_r / pot.l_r)
    assert curvature > 0
    assert collapse_curvature(n, p.potential, alpha1) == pytest.approx(curvature, rel=1e-12)

    def u(r):
        return pot.c_r * math.exp(-r * r / pot.l_r) - pot.c_a * math.exp(-r * r / pot.l_a)

    pile = n * (n - 1) / 2 * (u(0.0) - (u(s_d) if math.isfinite(s_d) else 0.0))
    data = C.formation_section(p).data
    lowest = data["lowest_minimum"]["phi_continuous"]
    # solves stop at relative residual 1e-8: Phi_c is then exact to ~1e-16 relative
    assert lowest <= pile + 1e-9 * max(1.0, abs(pile)), (lowest, pile, data["search_stopped"])


def test_one_robot_has_no_separation_to_report():
    """interface.md s. 2: safe_separation is null for one robot (no pair), like min_spacing."""
    from cno_analysis.check.formation_section import formation_section
    from cno_analysis.params import Params

    s = formation_section(Params().replace(formation={"n_robots": 1}))
    assert s.data["safe_separation"] is None and s.data["min_spacing"] is None
    assert "formation.safe_separation" not in [c.name for c in s.checks]


def test_a_search_cut_short_by_its_budget_never_passes_safe_separation(monkeypatch):
    """Issue 25: a pass rested on 9 starts of a search stopped by its work cap, and a tighter
    stable formation existed. A truncated search may fail (a violation found is real) but
    never pass."""
    from cno_analysis.check.formation_section import formation_section
    from cno_analysis.formation import search

    p = params.DEFAULT.replace(formation={"n_robots": 6})
    full = formation_section(p)
    assert not full.data["search_truncated"]
    assert {c.name: c.status for c in full.checks}["formation.safe_separation"] == "pass"
    monkeypatch.setattr(search, "search_work", lambda n: 100.0)   # a few starts, then the cap
    cut = formation_section(p)
    assert cut.data["search_truncated"] and cut.data["safe_separation"] is True
    chk = {c.name: c for c in cut.checks}["formation.safe_separation"]
    assert chk.status == INCONCLUSIVE and "stopped on its budget" in chk.detail


def test_the_work_cap_grows_with_the_pairs():
    from cno_analysis.formation import search

    assert search.search_work(2) == search.search_work(search.SEARCH_WORK_N) == search.SEARCH_WORK
    assert search.search_work(4 * search.SEARCH_WORK_N) == pytest.approx(16 * search.SEARCH_WORK)
