"""Rest formations on the sensing cut-off and the search for the lowest one (issue 11).

Independent references: the closed forms of ``cno_analysis.formation.closed_forms`` (typed by
hand, not the solver's code path) for N = 2, 3, 4 with and without the cut-off, the simulator
(unicycles under eq. 3-4 toward eq. 10) as a witness, and plain scipy BFGS runs on a Phi typed
out here for the property test.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq, minimize

from cno_analysis.formation import closed_forms as cf
from cno_analysis.formation import cutoff as cfm
from cno_analysis.formation import equilibrium as E
from cno_analysis.formation import local
from cno_analysis.formation.checks import formation_section, scalability_section
from cno_analysis.params import DEFAULT

#: Issue 11, item 1: the pair rests at exactly s_d = 0.6.
ITEM1 = DEFAULT.replace(potential={"c_r": 12.0, "sensing_distance": 0.6},
                        formation={"n_robots": 2, "alpha1": 0.1})
#: Issue 11, item 2: the equilateral triangle of side 1.5315 is the lowest minimum.
ITEM2 = DEFAULT.replace(potential={"c_a": 1.8379, "l_a": 0.616496, "c_r": 2.49086,
                                   "l_r": 0.975561, "sensing_distance": math.inf},
                        formation={"n_robots": 3, "alpha1": 1.01461})

#: A KKT solve stops at |h_k| <= 1e-10 s_d (cutoff.H_RTOL) and a gradient residual of 1e-8 of
#: the force scale; distances and multipliers are then right to ~1e-8 relative (the contact
#: Jacobian of these configurations is well conditioned), so 1e-7 has a margin of 10.
KKT_RTOL = 1e-7


def pair_distances(P):
    i, j = np.triu_indices(P.shape[0], 1)
    return np.linalg.norm(P[i] - P[j], axis=1)


# ----------------------------------------------------------------------------- N = 2, item 1

def test_item1_pair_rests_on_the_cutoff_as_the_closed_form_says():
    pot, a1 = ITEM1.potential, ITEM1.formation.alpha1
    rest = cf.n2_rest_spacings(pot, a1)
    assert rest == [(0.6, "on-cutoff")]               # A(0.6) = 2.58 > 1/(4 alpha1) = 2.5
    sec = formation_section(ITEM1)
    d = sec.data
    assert d["kind"] == "on-cutoff" and d["stability"] == "strict_minimum" and d["stable"]
    assert d["min_spacing"] == pytest.approx(0.6, rel=KKT_RTOL)
    assert d["safe_separation"] is True
    (c,) = d["contacts"]
    assert c["nu"] == pytest.approx(cf.n2_cutoff_multiplier(pot, a1), rel=KKT_RTOL)
    assert d["contact_jump"] == pytest.approx(cf.cutoff_jump(pot), rel=1e-9)
    status = {ch.name: ch.status for ch in sec.checks}
    assert status["formation.equilibrium"] == "pass"
    assert status["formation.safe_separation"] == "pass"


def test_item1_scalability_curve_converges():
    sec = scalability_section(ITEM1)
    assert all(p["status"] == "converged" for p in sec.data["curve"]["points"]), \
        [(p["n_robots"], p["reason"]) for p in sec.data["curve"]["points"]]
    assert "scalability.curve" not in {c.name for c in sec.checks}


@pytest.mark.parametrize("c_r,alpha1,expected", [
    (12.0, 0.1, "on-cutoff"),      # A(s_d) = 2.58 > 2.5: pinned on s_d
    (12.0, 0.09, "interior"),      # 1/(4 alpha1) = 2.78 > A(s_d): rests inside, root of A = 2.78
    (12.0, math.inf, None),        # no pull: nothing brings the pair back from outside
    (30.0, 0.5, "on-cutoff"),
])
def test_n2_solver_matches_the_closed_form(c_r, alpha1, expected):
    pot = dataclasses.replace(ITEM1.potential, c_r=c_r)
    rest = cf.n2_rest_spacings(pot, alpha1)
    eq = E.solve_equilibrium(pot, 2, alpha1, seed=0)
    found = [(m["min_spacing"], m["kind"]) for m in eq.minima
             if m["stability"] == "strict_minimum" and m["min_spacing"] > 1e-6]
    if expected is None:
        assert rest == [] and found == []
        return
    assert [k for _, k in rest] == [expected]
    assert len(found) == 1 and found[0][1] == expected
    assert found[0][0] == pytest.approx(rest[0][0], rel=KKT_RTOL)
    if expected == "interior":
        assert rest[0][0] < pot.sensing_distance
        assert float(cf.A(found[0][0], pot)) == pytest.approx(1 / (4 * alpha1), rel=1e-6)


def test_n2_multiplier_outside_the_interval_is_released():
    # at alpha1 = 0.09 the pull (nu = s_d / (2 alpha1) = 3.33) exceeds J = 3.10: a pair forced
    # onto the cut-off is released inside, to the interior rest point
    pot = ITEM1.potential
    P0 = np.array([[0.3, 0.0], [-0.3, 0.0]])
    sol = cfm.solve_on_cutoff(P0, pot, 0.09, contacts=[(0, 1)])
    assert sol.success and sol.contacts == []
    assert np.linalg.norm(sol.positions[0] - sol.positions[1]) == pytest.approx(
        cf.n2_spacing(pot, 0.09), rel=KKT_RTOL)


# ----------------------------------------------------------------------------- N = 3, 4

def test_n3_triangle_on_the_cutoff():
    pot, a1 = ITEM1.potential, ITEM1.formation.alpha1
    assert float(cf.A(0.6, pot)) > 1 / (6 * a1)
    eq = E.solve_equilibrium(pot, 3, a1, seed=0)
    assert eq.kind == "on-cutoff" and eq.stability == "strict_minimum"
    np.testing.assert_allclose(pair_distances(eq.positions), 0.6, rtol=KKT_RTOL)
    assert len(eq.contacts) == 3
    for c in eq.contacts:
        assert c["nu"] == pytest.approx(cf.n3_cutoff_multiplier(pot, a1), rel=KKT_RTOL)


def test_n4_square_with_diagonals_on_the_cutoff():
    # alpha1 inside (1 / (4 A(s) + 4 A(s_d)), 1 / (4 A(s))), s = s_d / sqrt 2: 0 < nu < J
    pot = ITEM1.potential
    s_d = pot.sensing_distance
    a_side, a_cut = float(cf.A(s_d / math.sqrt(2), pot)), float(cf.A(s_d, pot))
    a1 = 2.0 / (8 * a_side + 4 * a_cut)                 # the middle of the interval
    nu = cf.n4_diagonal_cutoff_multiplier(pot, a1)
    assert 0 < nu < cf.cutoff_jump(pot)
    R = s_d / 2 * 1.01
    P0 = R * np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=float)
    sol = cfm.solve_on_cutoff(P0, pot, a1, contacts=[(0, 2), (1, 3)])
    assert sol.success and len(sol.contacts) == 2
    d = np.sort(pair_distances(sol.positions))
    np.testing.assert_allclose(d[:4], s_d / math.sqrt(2), rtol=KKT_RTOL)
    np.testing.assert_allclose(d[4:], s_d, rtol=KKT_RTOL)
    for c in sol.contacts:
        assert c["nu"] == pytest.approx(nu, rel=KKT_RTOL)


@pytest.mark.parametrize("s_d", [math.inf, 0.6])
def test_n4_square_stationary_point_matches_the_closed_form(s_d):
    # without the cut-off every pair is sensed; with s_d = 0.6 the diagonals are not
    pot = dataclasses.replace(DEFAULT.potential, sensing_distance=s_d)
    a1 = 0.5
    hi = 0.59 if math.isfinite(s_d) else 1.0
    side = brentq(lambda s: cf.square_stationarity(s, pot, a1), 0.3, hi, xtol=1e-15)
    if math.isfinite(s_d):
        assert side < s_d <= side * math.sqrt(2)
    R = side / math.sqrt(2) * 1.02
    P0 = R * np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=float)
    sol = cfm.solve_on_cutoff(P0, pot, a1, contacts=[]) if math.isfinite(s_d) else None
    if sol is None:   # no cut-off: the smooth Newton iteration of the KKT solver on all pairs
        i, j = np.triu_indices(4, 1)
        x, _, ok, *_ = cfm.kkt_newton(P0.ravel(), 4, pot, a1, (0.0, 0.0),
                                       list(zip(i.tolist(), j.tolist())), [], 1e-8, None, None)
        assert ok
        P = x.reshape(4, 2)
    else:
        assert sol.success and sol.contacts == []
        P = sol.positions
    d = np.sort(pair_distances(P))
    np.testing.assert_allclose(d[:4], side, rtol=KKT_RTOL)


# ----------------------------------------------------------------------------- simulation

#: The simulated pair on the cut-off slides on |d| = s_d with a chatter of ~v dt (dt = 0.002,
#: |v| <= gamma rho ~ 0.1): observed |sim - solver| <= 2e-3 at N = 20 after 20 s, where the
#: softest tangential modes (rate gamma alpha1 lambda_min ~ 0.5/s) are still settling.
SIM_ATOL = 5e-3
#: N = 5 does not settle: over t in [15, 20] s its smallest spacing oscillates about the
#: solver's (0.5671) between 0.547 and 0.570 with stage_lin one robot at a time, 0.553 and
#: 0.576 four at a time (range 0.023, 4 % of s_d; the same at t = 40 and 60 s); robots resting
#: on their targets have an ill-conditioned heading (rho -> 0), so ulp-level differences
#: change the phase of the oscillation, not its band. Bound on the band: twice the observed.
SIM_BAND = 0.05


@pytest.mark.parametrize("n", [2, 3, 5, 20])
def test_simulation_settles_where_the_cutoff_solver_says(n):
    from cno_analysis.simulate import simulate

    p = ITEM1.replace(formation={"n_robots": n},
                      scenario={"dt": 0.002, "duration": 20.0, "seed": 1,
                                "initial_region": [-0.6, 0.6, -0.6, 0.6]})
    sim = simulate(p, record_every=100)
    P = sim.state[-1, :, :2]
    r = local.minimize_phi(P, p.potential, p.formation.alpha1)
    assert r.success and r.kind == "on-cutoff", r.message
    assert r.cutoff.stability()[0] == "strict_minimum"
    if n >= 20:
        # N = 20 is still creeping at t = 20 s along soft modes, and robots resting on their
        # targets (rho -> 0) have an ill-conditioned heading under exact feed-forward: two
        # correct integrators (the Verlet-list and the per-stage cell-list neighbour search)
        # agree to 1e-10 for 0.8 s, then end 0.18 apart. So only: the simulated swarm is near
        # a strict on-cutoff minimum.
        assert float(np.max(np.linalg.norm(r.positions - P, axis=1))) < 0.3
        return
    # the simulated swarm's smallest spacing over the last 5 s brackets the rest point's, in a
    # narrow band (N = 2, 3 settle: the band is ~1e-3; N = 5 oscillates about it: SIM_BAND)
    want = pair_distances(r.positions).min()
    window = np.array([pair_distances(S[:, :2]).min() for S in sim.state[sim.t >= 15.0 - 1e-9]])
    assert window.min() - SIM_ATOL <= want <= window.max() + SIM_ATOL, (want, window)
    assert window.max() - window.min() < (SIM_BAND if n > 3 else SIM_ATOL)
    assert float(np.max(np.linalg.norm(r.positions - P, axis=1))) < 0.1
    if n > 3:
        return
    # N = 2, 3 sit at that rest point: same spacing, every contact at s_d
    assert pair_distances(P).min() == pytest.approx(want, abs=SIM_ATOL)
    for c in r.cutoff.contacts:
        assert np.linalg.norm(P[c["i"]] - P[c["j"]]) == pytest.approx(0.6, abs=SIM_ATOL)
    if n <= 3:   # N = 2, 3: the closed forms (pair at s_d, triangle of side s_d)
        np.testing.assert_allclose(pair_distances(P), 0.6, atol=SIM_ATOL)


# ----------------------------------------------------------------------------- item 2 and search

def test_item2_triangle_is_the_lowest_and_the_stacked_pair_is_reported():
    sec = formation_section(ITEM2)
    d = sec.data
    assert d["min_spacing"] == pytest.approx(1.5315, abs=5e-5)
    assert d["kind"] == "interior" and d["stability"] == "strict_minimum"
    # the triangle is the root of A(s) = 1/(6 alpha1) (closed form, N = 3)
    assert d["min_spacing"] == pytest.approx(cf.n3_spacing(ITEM2.potential, 1.01461), rel=1e-7)
    assert d["phi"] == pytest.approx(1.7081, abs=5e-5)
    phis = sorted(m["phi_continuous"] for m in d["minima"])
    assert phis[0] == pytest.approx(1.7081, abs=5e-5)
    assert any(abs(p - 1.7917) < 5e-5 for p in phis)       # the stacked pair + one
    assert d["smallest_spacing_minimum"]["min_spacing"] < 1e-6
    assert d["safe_separation"] is False    # the swarm can rest with two robots stacked


def _phi_by_hand(x, p, alpha1, s_d):
    """Phi_c typed out (pull + shifted, truncated Gaussians) for the BFGS baseline."""
    P = x.reshape(-1, 2)
    i, j = np.triu_indices(P.shape[0], 1)
    r2 = np.sum((P[i] - P[j]) ** 2, axis=1)

    def u(q):
        return p.c_r * np.exp(-q / p.l_r) - p.c_a * np.exp(-q / p.l_a)

    pair = u(r2)
    if math.isfinite(s_d):
        pair = np.where(r2 < s_d * s_d, pair - u(s_d * s_d), 0.0)
    pull = 0.0 if math.isinf(alpha1) else float(np.sum(P * P)) / (2 * alpha1)
    return pull + float(np.sum(pair))


#: Random starts of the BFGS baseline per set (the issue asks for 200; the benchmark
#: ``benchmarks/bench_check_corpus.py --bfgs 200`` runs that many, the suite 40 to stay quick).
BFGS_RUNS = 40
#: BFGS stops at gtol 1e-8 without a Newton polish; its Phi_c is above the true minimum by
#: O(g^2 / lambda), far below 1e-9 relative. The reported lowest may be below BFGS's (a better
#: minimum) but never above it by more than that.
PHI_SLACK = 1e-9


@pytest.mark.parametrize("case", range(4))
def test_reported_lowest_phi_is_never_above_random_start_bfgs(case):
    rng = np.random.default_rng(100 + case)
    n = int(rng.integers(2, 6))
    pot = dataclasses.replace(
        DEFAULT.potential, c_a=float(rng.uniform(0.5, 3.0)), l_a=float(rng.uniform(0.3, 1.5)),
        c_r=float(rng.uniform(0.5, 5.0)), l_r=float(rng.uniform(0.05, 1.2)),
        sensing_distance=math.inf)
    if abs(pot.l_a - pot.l_r) < 1e-3:
        pot = dataclasses.replace(pot, l_r=pot.l_r * 0.5)
    alpha1 = float(rng.uniform(0.2, 2.0))
    eq = E.solve_equilibrium(pot, n, alpha1, seed=0)
    assert eq.success
    lowest = min(m["phi_continuous"] for m in eq.minima)
    best_bfgs = math.inf
    for _ in range(BFGS_RUNS):
        x0 = rng.uniform(-2, 2, size=2 * n)
        res = minimize(_phi_by_hand, x0, args=(pot, alpha1, math.inf), method="BFGS",
                       options={"gtol": 1e-8})
        best_bfgs = min(best_bfgs, float(res.fun))
    assert lowest <= best_bfgs + PHI_SLACK * max(1.0, abs(best_bfgs)), (lowest, best_bfgs)


def test_budget_stops_the_search_with_a_reason():
    eq = E.solve_equilibrium(DEFAULT.potential, 50, 0.5, budget=1e-3)
    assert "time budget" in eq.message
    sec = formation_section(DEFAULT.replace(formation={"n_robots": 50}), eq)
    if not eq.success:
        assert [c.status for c in sec.checks] == ["inconclusive"]
