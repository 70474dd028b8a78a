"""The simulator's right-hand side against independent computations.

- compiled C kernels vs the same kernels evaluated by CasADi (backend="casadi");
- both vs a reference assembled here directly from the model's Functions: the all-pairs
  ``n_robot_force`` (eq. 7 with the cut-off) and dF/dt by automatic differentiation of that
  total force (not the simulator's per-pair Jacobian sums);
- the neighbour list vs all pairs;
- the obstacle offset (eq. 8) in both readings vs the rotation written out in numpy;
- leader following: robot 0 ignores the others.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from cno_analysis.model import numeric as num
from cno_analysis.model import symbolic as sym
from cno_analysis.params import DEFAULT
from cno_analysis.simulate import kernels
from cno_analysis.simulate import tolerances as tol
from cno_analysis.simulate.backends import CasadiBackend, CompiledBackend, make_par
from cno_analysis.simulate.neighbours import NeighbourList


def random_state(n, side, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-side, side, n), rng.uniform(-side, side, n),
                            rng.uniform(-math.pi, math.pi, n)])


def no_obstacle(n):
    return np.zeros(n), np.ascontiguousarray(np.column_stack([np.ones(n), np.zeros(n)]))


def reference_rhs(params, q, ref4):
    """q_dot of the closed loop from the model's Functions only (no simulator code)."""
    n = q.shape[0]
    pot, tr, fo = params.potential, params.tracking, params.formation
    theta = num.theta(pot)
    P = q[:, :2]
    Fsym = sym.n_robot_force(n)
    F = np.asarray(Fsym(P.T, theta, pot.sensing_distance)).T
    gains = [tr.k, tr.gamma]
    ff = 1.0 if tr.feedforward == "exact" else 0.0
    Pd = np.zeros((n, 2))
    Pdot = np.zeros((n, 2))
    for i in range(n):
        Pd[i] = np.asarray(sym.desired_point()(ref4[:2], F[i], 0, [0, 0], fo.alpha1,
                                               fo.alpha2)).ravel()
        v = float(sym.tracking_law()(q[i], Pd[i], [0, 0], gains, 0)[0])
        v = min(max(v, -tr.v_max), tr.v_max)
        Pdot[i] = np.asarray(sym.unicycle()(q[i], v, 0)).ravel()[:2]
    Ps = ca.SX.sym("P", 2, n)
    Fs = Fsym(Ps, theta, pot.sensing_distance)
    dF_fun = ca.Function("dF", [Ps], [ca.jtimes(ca.vec(Fs), ca.vec(Ps), ca.DM(Pdot.T.ravel(order="F")))])
    dF = np.asarray(dF_fun(P.T)).reshape(n, 2)
    qdot = np.zeros((n, 3))
    for i in range(n):
        Pd_dot = ref4[2:] + fo.alpha1 * dF[i]
        v, w = sym.tracking_law()(q[i], Pd[i], Pd_dot, gains, ff)[:2]
        v = min(max(float(v), -tr.v_max), tr.v_max)
        w = min(max(float(w), -tr.w_max), tr.w_max)
        qdot[i] = np.asarray(sym.unicycle()(q[i], v, w)).ravel()
    return qdot, Pd


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("feedforward", ["exact", "none"])
@pytest.mark.parametrize("v_max", [math.inf, 0.7])
def test_rhs_matches_model_functions(feedforward, v_max):
    p = DEFAULT.replace(tracking={"feedforward": feedforward, "v_max": v_max, "w_max": 3.0},
                        potential={"sensing_distance": 1.2})
    q = random_state(12, 1.5, seed=1)
    ref4 = np.array([0.3, -0.2, 0.5, 0.1])
    so, rot = no_obstacle(12)
    nl = NeighbourList(12, 1.2)
    nl.build(q)
    want_qdot, want_Pd = reference_rhs(p, q, ref4)
    for backend in (CompiledBackend, CasadiBackend):
        qdot, out, Pd, _r2, _near = backend(make_par(p), 12).rhs(q, ref4, so, rot, nl)
        assert _rel(qdot, want_qdot) < tol.COMPILED_VS_CASADI, backend.name
        assert _rel(Pd, want_Pd) < tol.COMPILED_VS_CASADI, backend.name


@pytest.mark.parametrize("leader", [False, True])
@pytest.mark.parametrize("mode", ["direction", "literal"])
def test_compiled_matches_casadi_backend(leader, mode):
    p = DEFAULT.replace(leader={"enabled": leader}, obstacle_avoidance={"mode": mode},
                        tracking={"v_max": 2.0})
    n = 40
    q = random_state(n, 2.0, seed=2)
    rng = np.random.default_rng(3)
    so = (rng.uniform(size=n) < 0.5).astype(float)
    th = rng.uniform(2.0, 2 * math.pi, n) * so
    rot = np.ascontiguousarray(np.column_stack([np.cos(th), np.sin(th)]))
    nl = NeighbourList(n, p.potential.sensing_distance)
    nl.build(q)
    ref4 = np.array([1.0, 0.5, -0.3, 0.8])
    a = CompiledBackend(make_par(p), n).rhs(q, ref4, so, rot, nl)
    b = CasadiBackend(make_par(p), n).rhs(q, ref4, so, rot, nl)
    for x, y in zip(a, b):
        assert _rel(x, y) < tol.COMPILED_VS_CASADI


def test_compiled_rk4_step_matches_casadi_rk4_step():
    p = DEFAULT
    n = 25
    q = random_state(n, 2.0, seed=4)
    so, rot = no_obstacle(n)
    nl = NeighbourList(n, p.potential.sensing_distance)
    nl.build(q)
    ref3 = np.array([[0, 0, 0.2, 0], [0.001, 0, 0.2, 0], [0.002, 0, 0.2, 0]], dtype=float)
    ca_ = CompiledBackend(make_par(p), n).rk4(q, 0.01, ref3, so, rot, nl)
    cb = CasadiBackend(make_par(p), n).rk4(q, 0.01, ref3, so, rot, nl)
    assert ca_[0] == cb[0] == 0
    assert _rel(ca_[1], cb[1]) < tol.COMPILED_VS_CASADI


def test_neighbour_list_matches_all_pairs():
    """Forces through the cell-free k-d tree list equal the all-pairs sum with the cut-off."""
    p = DEFAULT.replace(potential={"sensing_distance": 1.0})
    n = 600
    q = random_state(n, 8.0, seed=5)
    so, rot = no_obstacle(n)
    near = NeighbourList(n, 1.0)
    near.build(q)
    full = NeighbourList(n, math.inf)
    full.build(q)
    assert near.npairs < full.npairs / 10
    ref4 = np.zeros(4)
    be = CompiledBackend(make_par(p), n)
    a = be.rhs(q, ref4, so, rot, near)
    b = be.rhs(q, ref4, so, rot, full)
    assert _rel(a[0], b[0]) < tol.NEIGHBOUR_VS_ALL_PAIRS
    assert _rel(a[2], b[2]) < tol.NEIGHBOUR_VS_ALL_PAIRS
    # ... and P_d - P_r = alpha1 F matches an all-pairs sum of the model's pair force.
    i, j = np.triu_indices(n, k=1)
    d = q[i, :2] - q[j, :2]
    keep = np.hypot(d[:, 0], d[:, 1]) < 1.0
    f, _J = num.pair_force_batch(d[keep], p.potential)
    F = np.zeros((n, 2))
    np.add.at(F, i[keep], f)
    np.add.at(F, j[keep], -f)
    assert _rel((a[2] - ref4[:2]) / p.formation.alpha1, F) < tol.NEIGHBOUR_VS_ALL_PAIRS


def test_neighbour_list_stays_exact_within_half_skin():
    """After moving every robot by less than skin/2 the old list still gives the exact force."""
    p = DEFAULT.replace(potential={"sensing_distance": 1.0})
    n = 400
    q = random_state(n, 6.0, seed=6)
    nl = NeighbourList(n, 1.0)
    nl.build(q)
    rng = np.random.default_rng(7)
    step = rng.normal(size=(n, 2))
    step *= (0.49 * nl.skin) / np.linalg.norm(step, axis=1, keepdims=True)
    moved = q.copy()
    moved[:, :2] += step
    assert nl.valid(moved)
    fresh = NeighbourList(n, 1.0)
    fresh.build(moved)
    so, rot = no_obstacle(n)
    be = CompiledBackend(make_par(p), n)
    a = be.rhs(moved, np.zeros(4), so, rot, nl)
    b = be.rhs(moved, np.zeros(4), so, rot, fresh)
    assert _rel(a[2], b[2]) < tol.NEIGHBOUR_VS_ALL_PAIRS
    moved[0, :2] += nl.skin  # now beyond half the skin: the list must say it expired
    assert not nl.valid(moved)


@pytest.mark.parametrize("literal", [0.0, 1.0])
def test_obstacle_offset_is_eq8_rotation(literal):
    """P_d of stage A with s_o = 1 equals P_r + alpha1 F + alpha2 R(theta) base, R as in eq. 8."""
    q = np.array([0.4, -1.1, 0.7])
    P_r, F, theta, a1, a2 = np.array([2.0, 1.0]), np.array([0.3, -0.2]), 2.5, 0.5, 0.8
    R = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
    base = q[:2] if literal else P_r + a1 * F - q[:2]
    want = P_r + a1 * F + a2 * R @ base
    got = kernels.stage_a()(q, P_r, F, 1.0, [math.cos(theta), math.sin(theta)], literal,
                            [a1, a2], [5, 5], math.inf)[0]
    assert np.allclose(np.asarray(got).ravel(), want, rtol=0, atol=1e-14)
    off = kernels.stage_a()(q, P_r, F, 0.0, [math.cos(theta), math.sin(theta)], literal,
                            [a1, a2], [5, 5], math.inf)[0]
    assert np.allclose(np.asarray(off).ravel(), P_r + a1 * F, rtol=0, atol=1e-15)


def test_leader_ignores_formation_and_followers_track_it():
    p = DEFAULT.replace(leader={"enabled": True})
    n = 6
    q = random_state(n, 0.6, seed=8)
    so, rot = no_obstacle(n)
    nl = NeighbourList(n, math.inf)
    nl.build(q)
    ref4 = np.array([3.0, 1.0, 0.5, 0.0])
    qdot, out, Pd, _, _near = CompiledBackend(make_par(p), n).rhs(q, ref4, so, rot, nl)
    # robot 0 alone: the same as a one-robot swarm tracking the reference
    alone = CompiledBackend(make_par(p.replace(leader={"enabled": False})), 1)
    nl1 = NeighbourList(1, math.inf)
    nl1.build(q[:1])
    q0dot, _o, Pd0, _r, _near = alone.rhs(q[:1].copy(), ref4, *no_obstacle(1), nl1)
    assert np.array_equal(qdot[0], q0dot[0]) and np.array_equal(Pd[0], Pd0[0])
    # followers: P_d = P_0 + alpha1 F_i, F_i including the leader's repulsion/attraction
    F = num.n_robot_force(q[:, :2], p.potential)
    assert _rel(Pd[1:], q[0, :2] + p.formation.alpha1 * F[1:]) < tol.COMPILED_VS_CASADI


def test_thread_count_does_not_change_the_result():
    p = DEFAULT
    n = 300
    q = random_state(n, 6.0, seed=9)
    so, rot = no_obstacle(n)
    nl = NeighbourList(n, p.potential.sensing_distance)
    nl.build(q)
    a = CompiledBackend(make_par(p), n, threads=1).rhs(q, np.zeros(4), so, rot, nl)
    b = CompiledBackend(make_par(p), n, threads=2).rhs(q, np.zeros(4), so, rot, nl)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)


def test_pair_kernel_of_the_pair_loop_matches_the_model_and_ignores_its_lane_partner():
    """The pair loop evaluates the generated pair kernel two pairs at a time (libmvec's exp when
    available): its f and J equal the model's ``pair_force`` evaluated by CasADi, and a pair's
    bits do not depend on which pair shares its vector (so not on the thread's share either)."""
    from cno_analysis.simulate import compiled

    lib = compiled.load()
    rng = np.random.default_rng(12)
    d = rng.uniform(-2.0, 2.0, (257, 2))  # odd: the last pair fills both lanes
    theta = sym.potential_vector(DEFAULT.potential)
    f, J, _two_lane = lib.pair_values(d, theta)
    m = d.shape[0]
    fm, Jm = sym.pair_force().map(m)(d.T, np.tile(np.array(theta)[:, None], (1, m)))
    fm = np.asarray(fm).T
    Jm = np.asarray(Jm).reshape(2, m, 2).transpose(1, 0, 2)
    assert _rel(f, fm) < tol.COMPILED_VS_CASADI
    assert _rel(J, Jm) < tol.COMPILED_VS_CASADI
    fr, Jr, _ = lib.pair_values(d[::-1], theta)
    assert np.array_equal(fr[::-1], f) and np.array_equal(Jr[::-1], J)
    for i in (0, 1, 100, m - 1):
        fi, Ji, _ = lib.pair_values(d[i:i + 1], theta)
        assert np.array_equal(fi[0], f[i]) and np.array_equal(Ji[0], J[i])


def test_rk4_step_is_bitwise_the_same_for_any_thread_count_and_skin():
    """The fused RK4 step: per-robot gathers in CSR order for every thread count, exact zeros
    from listed pairs beyond the cut-off, so neither the thread count (odd shares included) nor
    the neighbour list's skin changes a bit of the step."""
    p = DEFAULT
    n = 301
    q = random_state(n, 6.0, seed=10)
    so, rot = no_obstacle(n)
    ref3 = np.array([[0.1, 0.0, 0.2, 0.0], [0.2, 0.0, 0.2, 0.0], [0.3, 0.0, 0.2, 0.0]])
    got = []
    # robots up to ~8 from the reference move up to gamma * 8 * dt ~ 0.4 per step: skins of 3
    # and more keep the list valid over the step
    for threads, skin in ((1, 3.0), (2, 3.0), (3, 3.0), (1, 4.5)):
        nl = NeighbourList(n, p.potential.sensing_distance, skin=skin)
        nl.build(q)
        be = CompiledBackend(make_par(p), n, threads=threads)
        code, q1, out, Pd, _r2, _near2 = be.rk4(q, 0.01, ref3, so, rot, nl)
        assert code == 0
        got.append((q1.copy(), out.copy(), Pd.copy()))
    for other in got[1:]:
        for x, y in zip(got[0], other):
            assert np.array_equal(x, y)
