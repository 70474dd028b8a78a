"""The simulator's right-hand side against independent computations.

- compiled C kernels vs the same kernels evaluated by CasADi (backend="casadi");
- both vs a reference assembled here directly from the model's Functions: the all-pairs
  ``n_robot_force`` (eq. 7 with the cut-off) and dF/dt by automatic differentiation of that
  total force (not the simulator's per-pair Jacobian sums);
- the cell list (rebuilt at every RK4 stage) vs brute force over all pairs, on layouts chosen to
  break it and on swarms so fast that every stage has pairs the step's start did not have;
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


def random_state(n, side, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-side, side, n), rng.uniform(-side, side, n),
                            rng.uniform(-math.pi, math.pi, n)])


#: The reference at t, t + dt/2 and t + dt (P_r, P_r_dot) of the whole-step tests: moving at 0.2.
MOVING_REF3 = np.array([[0.1, 0.0, 0.2, 0.0], [0.2, 0.0, 0.2, 0.0], [0.3, 0.0, 0.2, 0.0]])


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
    want_qdot, want_Pd = reference_rhs(p, q, ref4)
    for backend in (CompiledBackend, CasadiBackend):
        qdot, out, Pd, _near = backend(make_par(p), 12).rhs(q, ref4, so, rot)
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
    ref4 = np.array([1.0, 0.5, -0.3, 0.8])
    a = CompiledBackend(make_par(p), n).rhs(q, ref4, so, rot)
    b = CasadiBackend(make_par(p), n).rhs(q, ref4, so, rot)
    for x, y in zip(a[:3], b[:3]):
        assert _rel(x, y) < tol.COMPILED_VS_CASADI
    # near2: the same squared distances (inf beyond the cell radius), both from d = P_i - P_j
    assert np.array_equal(np.isinf(a[3]), np.isinf(b[3]))
    assert _rel(a[3][np.isfinite(a[3])], b[3][np.isfinite(b[3])]) < tol.COMPILED_VS_CASADI


def test_compiled_rk4_step_matches_casadi_rk4_step():
    p = DEFAULT
    n = 25
    q = random_state(n, 2.0, seed=4)
    so, rot = no_obstacle(n)
    ref3 = np.array([[0, 0, 0.2, 0], [0.001, 0, 0.2, 0], [0.002, 0, 0.2, 0]], dtype=float)
    ca_ = CompiledBackend(make_par(p), n).rk4(q, 0.01, ref3, so, rot)
    cb = CasadiBackend(make_par(p), n).rk4(q, 0.01, ref3, so, rot)
    assert _rel(ca_[0], cb[0]) < tol.COMPILED_VS_CASADI


def brute_force(q, potential):
    """All N(N-1)/2 pairs in numpy: F_i = sum over |d| < s_d of the model's pair force, and
    each robot's smallest squared distance (inf for a lone robot)."""
    n = q.shape[0]
    i, j = np.triu_indices(n, k=1)
    d = q[i, :2] - q[j, :2]
    r2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    keep = r2 < potential.sensing_distance ** 2
    F = np.zeros((n, 2))
    if np.any(keep):
        f, _J = num.pair_force_batch(d[keep], potential)
        np.add.at(F, i[keep], f)
        np.add.at(F, j[keep], -f)
    near2 = np.full(n, np.inf)
    np.minimum.at(near2, i, r2)
    np.minimum.at(near2, j, r2)
    return F, near2, int(np.count_nonzero(keep))


def _layout(kind, n, rng):
    if kind == "uniform":
        return random_state(n, 8.0, 5)
    if kind == "clusters":  # dense knots: hundreds of neighbours per robot
        c = rng.uniform(-20, 20, (6, 2))
        P = c[rng.integers(0, 6, n)] + rng.normal(0, 0.4, (n, 2))
    elif kind == "on-cell-edges":  # coordinates on multiples of the cell side, and next to them
        P = rng.integers(-6, 6, (n, 2)).astype(float) + rng.choice([0.0, 1e-12, -1e-12], (n, 2))
    elif kind == "far-from-origin":
        P = 1e5 + rng.uniform(-10, 10, (n, 2))
    elif kind == "sparse-wide":  # couples over 1800 strips: the counting sort, many strips
        base = rng.uniform(-900, 900, (n // 2, 2))
        P = np.concatenate([base, base + rng.uniform(-0.7, 0.7, base.shape)])
    elif kind == "sparse-wider":  # 1e4 strips > 4 n + 64: the sort falls back to qsort
        base = rng.uniform(-5000, 5000, (n // 2, 2))
        P = np.concatenate([base, base + rng.uniform(-0.7, 0.7, base.shape)])
    elif kind == "duplicates":  # robots on the same spot (d = 0: f = 0, J finite)
        P = np.repeat(rng.uniform(-3, 3, (n // 4, 2)), 4, axis=0)
    else:
        raise ValueError(kind)
    return np.column_stack([P, rng.uniform(-math.pi, math.pi, P.shape[0])])


@pytest.mark.parametrize("kind", ["uniform", "clusters", "on-cell-edges", "far-from-origin",
                                  "sparse-wide", "sparse-wider", "duplicates"])
@pytest.mark.parametrize("sensing", [1.0, math.inf])
def test_cell_list_finds_every_sensed_pair(kind, sensing):
    """P_d - P_r = alpha1 F_i: the compiled force over the cell list equals the brute-force sum
    over all pairs with the cut-off, and near2 each robot's exact nearest squared distance."""
    p = DEFAULT.replace(potential={"sensing_distance": sensing})
    q = _layout(kind, 600, np.random.default_rng(5))
    n = q.shape[0]
    so, rot = no_obstacle(n)
    ref4 = np.zeros(4)
    F, near2, sensed = brute_force(q, p.potential)
    assert sensed > 0
    be = CompiledBackend(make_par(p), n, threads=2)
    _qdot, _out, Pd, got_near2 = be.rhs(q, ref4, so, rot)
    assert be.directed_pairs == 2 * sensed
    assert _rel((Pd - ref4[:2]) / p.formation.alpha1, F) < tol.NEIGHBOUR_VS_ALL_PAIRS
    # the same subtraction and squares, so the same bits below the cell radius, inf above
    want = np.where(near2 < sensing ** 2, near2, np.inf)
    assert np.array_equal(got_near2, want)


def test_the_neighbour_sort_does_not_depend_on_the_previous_order():
    """The strips are sorted from the previous evaluation's order (insertion sort) or afresh
    (qsort, after a far move): the order is a strict total order of the positions, so the same
    state gives the same bits whatever came before (a fresh context, one that saw a shuffled
    far-away state, one that saw a nearby state)."""
    p = DEFAULT.replace(potential={"sensing_distance": 1.0})
    rng = np.random.default_rng(8)
    q = _layout("clusters", 500, rng)
    n = q.shape[0]
    so, rot = no_obstacle(n)
    ref4 = np.zeros(4)
    fresh = CompiledBackend(make_par(p), n, threads=2).rhs(q, ref4, so, rot)
    far = CompiledBackend(make_par(p), n, threads=1)
    far.rhs(q[rng.permutation(n)] * 7.0, ref4, so, rot)
    near = CompiledBackend(make_par(p), n, threads=3)
    near.rhs(q + rng.normal(0, 0.05, q.shape), ref4, so, rot)
    for be in (far, near):
        for x, y in zip(fresh, be.rhs(q, ref4, so, rot)):
            assert np.array_equal(x, y)


def _reference_rk4(p, q0, dt, ref3):
    """One RK4 step with :func:`reference_rhs` (all pairs at every stage) and its stages."""
    k1 = reference_rhs(p, q0, ref3[0])[0]
    q2 = q0 + 0.5 * dt * k1
    k2 = reference_rhs(p, q2, ref3[1])[0]
    q3 = q0 + 0.5 * dt * k2
    k3 = reference_rhs(p, q3, ref3[1])[0]
    q4 = q0 + dt * k3
    k4 = reference_rhs(p, q4, ref3[2])[0]
    return q0 + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), (q0, q2, q3, q4)


def _sensed(q, s_d):
    i, j = np.triu_indices(q.shape[0], k=1)
    d = q[i, :2] - q[j, :2]
    return {(a, b) for a, b, r in zip(i, j, np.hypot(d[:, 0], d[:, 1])) if r < s_d}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rk4_step_of_a_fast_swarm_senses_every_pair_at_every_stage(seed):
    """Robots ~50 units from P_r move at gamma rho ~ 250 units/s, 2.5 s_d per step: each RK4
    stage has sensed pairs that the step's start and the previous stage did not have (checked),
    so a list built once per step would miss them; the compiled step equals an RK4 step whose
    every stage sums over all pairs."""
    p = DEFAULT.replace(potential={"sensing_distance": 1.0})
    rng = np.random.default_rng(seed)
    n = 40
    q = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
                         rng.uniform(-math.pi, math.pi, n)])
    ref3 = np.array([[50.0, 0, 0, 0]] * 3)
    dt = 0.01
    want, stages = _reference_rk4(p, q, dt, ref3)
    pairs = [_sensed(s, 1.0) for s in stages]
    for before, after in zip(pairs, pairs[1:]):
        assert after - before, "the test needs new pairs at every stage"
    so, rot = no_obstacle(n)
    got = CompiledBackend(make_par(p), n).rk4(q, dt, ref3, so, rot)[0]
    assert np.max(np.hypot(*(want - q)[:, :2].T)) > 2.0  # really fast
    assert _rel(got, want) < tol.COMPILED_VS_CASADI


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
    ref4 = np.array([3.0, 1.0, 0.5, 0.0])
    qdot, out, Pd, _near = CompiledBackend(make_par(p), n).rhs(q, ref4, so, rot)
    # robot 0 alone: the same as a one-robot swarm tracking the reference
    alone = CompiledBackend(make_par(p.replace(leader={"enabled": False})), 1)
    q0dot, _o, Pd0, _near = alone.rhs(q[:1].copy(), ref4, *no_obstacle(1))
    assert np.array_equal(qdot[0], q0dot[0]) and np.array_equal(Pd[0], Pd0[0])
    # followers: P_d = P_0 + alpha1 F_i, F_i including the leader's repulsion/attraction
    F = num.n_robot_force(q[:, :2], p.potential)
    assert _rel(Pd[1:], q[0, :2] + p.formation.alpha1 * F[1:]) < tol.COMPILED_VS_CASADI


def test_thread_count_does_not_change_the_result():
    p = DEFAULT
    n = 300
    q = random_state(n, 6.0, seed=9)
    so, rot = no_obstacle(n)
    a = CompiledBackend(make_par(p), n, threads=1).rhs(q, np.zeros(4), so, rot)
    b = CompiledBackend(make_par(p), n, threads=2).rhs(q, np.zeros(4), so, rot)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)


@pytest.mark.parametrize("four", [False, True])
def test_pair_kernel_of_the_pair_loop_matches_the_model_and_ignores_its_lane_partner(four):
    """The pair loop evaluates the generated pair kernel two (SSE2) or four (AVX2, where the
    CPU has it) pairs at a time with libmvec's exp: its f and J equal the model's
    ``pair_force`` evaluated by CasADi, and a pair's bits do not depend on which pairs share
    its vector (so not on the thread's share or the chunking either)."""
    from cno_analysis.simulate import compiled

    lib = compiled.load()
    lanes = lib.set_lanes(four)
    try:
        rng = np.random.default_rng(12)
        d = rng.uniform(-2.0, 2.0, (257, 2))  # not a multiple of 4: the last group is short
        theta = sym.potential_vector(DEFAULT.potential)
        f, J, used = lib.pair_values(d, theta)
        assert used == lanes
        m = d.shape[0]
        fm, Jm = sym.pair_force().map(m)(d.T, np.tile(np.array(theta)[:, None], (1, m)))
        fm = np.asarray(fm).T
        Jm = np.asarray(Jm).reshape(2, m, 2).transpose(1, 0, 2)
        assert _rel(f, fm) < tol.COMPILED_VS_CASADI
        assert _rel(J, Jm) < tol.COMPILED_VS_CASADI
        fr, Jr, _ = lib.pair_values(d[::-1], theta)
        assert np.array_equal(fr[::-1], f) and np.array_equal(Jr[::-1], J)
        for i in (0, 1, 2, 3, 100, m - 1):
            fi, Ji, _ = lib.pair_values(d[i:i + 1], theta)
            assert np.array_equal(fi[0], f[i]) and np.array_equal(Ji[0], J[i])
    finally:
        lib.set_lanes(True)  # back to the default: the widest the CPU has


def _stage_inputs(m, seed):
    """m rows of stage_lin's inputs (q, P_r, F, s_o, rot_o, literal, alpha, gains, feedforward,
    v_max) spanning its branches: rho = 0 rows, headings far outside [-pi, pi], both obstacle
    readings, switches on and off, feed-forward on and off, v_max finite and infinite, a few
    non-finite entries."""
    rng = np.random.default_rng(seed)
    x = np.zeros((m, 17))
    x[:, 0:2] = rng.uniform(-5, 5, (m, 2))
    x[:, 2] = rng.uniform(-40, 40, m)
    x[:, 3:5] = rng.uniform(-5, 5, (m, 2))
    x[:, 5:7] = rng.normal(0, 2, (m, 2))
    x[:, 7] = rng.integers(0, 2, m)
    a = rng.uniform(0, 2 * np.pi, m)
    x[:, 8], x[:, 9] = np.cos(a), np.sin(a)
    x[:, 10] = rng.integers(0, 2, m)
    x[:, 11:13] = rng.uniform(0.05, 2.0, (m, 2))
    x[:, 13:15] = rng.uniform(0.1, 10.0, (m, 2))
    x[:, 15] = rng.integers(0, 2, m)
    x[:, 16] = rng.choice([np.inf, 0.7], m)
    x[:6, 3:5], x[:6, 5:7], x[:6, 7] = x[:6, 0:2], 0.0, 0.0   # at P_d: rho = 0
    x[6, 5] = np.nan
    x[7, 2] = np.inf
    return x


def _stage_by_casadi(x):
    f = kernels.stage_lin()
    m = x.shape[0]
    ins, o = [], 0
    for i in range(f.n_in()):
        k = f.numel_in(i)
        ins.append(x[:, o:o + k].T)
        o += k
    cols = []
    for v in f.map(m)(*ins):
        v = np.asarray(v)
        r, c = v.shape[0], v.shape[1] // m
        cols.append(v.reshape(r, m, c).transpose(1, 2, 0).reshape(m, r * c))
    return np.column_stack(cols)


@pytest.mark.parametrize("four", [False, True])
def test_stage_kernel_of_phase_a2_matches_the_model_and_ignores_its_lane_partners(four):
    """Phase A2 evaluates the generated stage_lin (eq. 3, 4, 8, 10) one robot at a time or four
    at a time (AVX2, libmvec's atan2, sin and cos): its outputs equal the model's Function
    evaluated by CasADi (the four-lane one within a few ulp of the angle, scaled by gamma rho:
    COMPILED_VS_CASADI), non-finite entries where CasADi has them, and a robot's bits do not
    depend on the robots sharing its vector (so not on the thread count either)."""
    from cno_analysis.simulate import compiled

    lib = compiled.load()
    lanes = lib.set_stage_lanes(four)
    try:
        x = _stage_inputs(1003, seed=21)  # not a multiple of 4: the last group is short
        y, used = lib.stage_values(x)
        assert used == lanes and (used == 4) == (four and lanes == 4)
        want = _stage_by_casadi(x)
        assert np.array_equal(np.isfinite(y), np.isfinite(want))
        ok = np.isfinite(want)
        assert np.max(np.abs(y - want)[ok] / np.maximum(1.0, np.abs(want[ok]))) \
            < tol.COMPILED_VS_CASADI
        yr, _ = lib.stage_values(x[::-1])
        assert np.array_equal(yr[::-1], y, equal_nan=True)
        for i in (0, 1, 2, 3, 6, 7, 500, 1002):
            yi, _ = lib.stage_values(x[i:i + 1])
            assert np.array_equal(yi[0], y[i], equal_nan=True)
    finally:
        lib.set_stage_lanes(True)  # back to the default: the widest the CPU has


def test_rk4_step_with_the_four_lane_stage_kernel_agrees_with_the_scalar_one():
    """The whole step (leader on, an obstacle switch on for some robots) with stage_lin four
    robots at a time and one at a time: the same to round-off."""
    from cno_analysis.simulate import compiled

    lib = compiled.load()
    p = DEFAULT.replace(leader={"enabled": True})
    n = 203
    q = random_state(n, 5.0, seed=13)
    so, rot = no_obstacle(n)
    so[::7] = 1.0
    rot[::7] = [np.cos(0.3), np.sin(0.3)]
    ref3 = MOVING_REF3
    got = []
    try:
        for four in (False, True):
            lib.set_stage_lanes(four)
            be = CompiledBackend(make_par(p), n, threads=2)
            got.append([a.copy() for a in be.rk4(q, 0.01, ref3, so, rot)[:3]])
    finally:
        lib.set_stage_lanes(True)
    for a, b in zip(*got):
        assert _rel(b, a) < tol.COMPILED_VS_CASADI


def test_rk4_step_is_bitwise_the_same_for_any_thread_count_cell_and_memory_budget(monkeypatch):
    """The fused RK4 step: every robot's sums run over its row in an order fixed by the
    positions (and the cell side), for every thread count (odd shares included); with no memory
    for the stored Jacobians phase C evaluates them again from the same d. Neither changes a
    bit of the step; another cell side reorders the sums (round-off only)."""
    p = DEFAULT
    n = 301
    q = random_state(n, 6.0, seed=10)
    so, rot = no_obstacle(n)
    ref3 = MOVING_REF3
    got = []
    # budget 0: no row stores its J; 6000 bytes: the first rows of each thread do, later ones
    # (and a row that does not fit) evaluate J again
    for threads, budget, cell in ((1, None, None), (2, None, None), (3, None, None),
                                  (2, 0, None), (1, 6000, None), (2, None, 3.0), (1, 0, 3.0)):
        if budget is not None:
            monkeypatch.setattr(tol, "ROW_JACOBIAN_BUDGET_BYTES", budget)
        be = CompiledBackend(make_par(p), n, threads=threads, cell=cell)
        monkeypatch.undo()
        q1, out, Pd, near2 = be.rk4(q, 0.01, ref3, so, rot)
        got.append((q1.copy(), out.copy(), Pd.copy()))
    for other in got[1:5]:
        for x, y in zip(got[0], other):
            assert np.array_equal(x, y)
    for x, y in zip(got[5], got[6]):
        assert np.array_equal(x, y)
    assert _rel(got[5][0], got[0][0]) < tol.NEIGHBOUR_VS_ALL_PAIRS


def test_streamed_jacobian_stores_change_no_bit_of_successive_rk4_steps(monkeypatch):
    """Phase A writes the stored Jacobians with streaming stores once they are large
    (``STREAM_J_MIN_BYTES`` in driver.c; the tests' swarms are below it): forced on, forced off
    and by size, on one to three threads and with a budget that stores only some rows, five
    successive steps (other threads read the streamed values in phase C after the fence and the
    barrier) are bitwise the same."""
    from cno_analysis.simulate import compiled

    lib = compiled.load()
    p = DEFAULT
    n = 401
    q0 = random_state(n, 6.0, seed=21)
    so, rot = no_obstacle(n)
    ref3 = MOVING_REF3
    runs = []
    previous = lib.set_stream_j(-1)
    try:
        for mode, threads, budget in ((0, 1, None), (1, 1, None), (1, 2, None), (1, 3, None),
                                      (-1, 2, None), (1, 2, 6000), (0, 2, 6000)):
            lib.set_stream_j(mode)
            if budget is not None:
                monkeypatch.setattr(tol, "ROW_JACOBIAN_BUDGET_BYTES", budget)
            be = CompiledBackend(make_par(p), n, threads=threads)
            monkeypatch.undo()
            q, states = q0, []
            for _ in range(5):
                q = be.rk4(q, 0.01, ref3, so, rot)[0].copy()
                states.append(q)
            runs.append(np.array(states))
    finally:
        lib.set_stream_j(previous)
    assert previous == -1   # the default: by size
    for other in runs[1:]:
        assert np.array_equal(other, runs[0])


@pytest.mark.parametrize("layout", ["square", "clusters", "wide", "one_nan"])
def test_the_parallel_neighbour_build_gives_the_serial_one_bit_for_bit(layout):
    """From ``PARALLEL_BUILD_MIN_N`` robots on, every thread takes part in the neighbour build
    (driver.c, build_strips_parallel): by fine cells while they fit, else one thread sorts
    (strips or qsort, here the wide and the non-finite layouts). Two successive RK4 steps (the
    second build starts from the first one's order) on one, two and three threads: the same
    bits, NaN included."""
    n = 2600          # > PARALLEL_BUILD_MIN_N (2048)
    rng = np.random.default_rng(31)
    if layout == "square":
        q = random_state(n, 25.0, seed=30)
    elif layout == "clusters":  # a few dense clusters: many robots a cell, long insertions
        centres = rng.uniform(-30.0, 30.0, (6, 2))
        P = centres[rng.integers(0, 6, n)] + rng.normal(0.0, 0.6, (n, 2))
        q = np.column_stack([P, rng.uniform(-math.pi, math.pi, n)])
    elif layout == "wide":      # strips x columns beyond 4 n + 64 cells: the serial sort
        q = random_state(n, 25.0, seed=32)
        q[::50, 0] *= 4000.0
    else:                       # a diverging robot: its NaN sorts last
        q = random_state(n, 25.0, seed=33)
        q[17, 0] = np.nan
    so, rot = no_obstacle(n)
    ref3 = MOVING_REF3
    got = []
    for threads in (1, 2, 3):
        be = CompiledBackend(make_par(DEFAULT), n, threads=threads, collide=0.1)
        with np.errstate(invalid="ignore"):
            q1, out, Pd, near2 = (a.copy() for a in be.rk4(q, 0.01, ref3, so, rot))
            q2 = be.rk4(q1, 0.01, ref3, so, rot)[0].copy()
        got.append((q1, out, Pd, near2, q2, be.collisions()))
    for other in got[1:]:
        for x, y in zip(got[0], other):
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
    assert np.isfinite(got[0][0]).all() == (layout != "one_nan")


def test_fallback_builds_without_libmvec_or_openmp_agree_with_the_default_build(monkeypatch):
    """The library as built without glibc's libmvec (scalar pair kernel) and without OpenMP
    (serial loops): the same RK4 step as the default build, to the last bits of exp."""
    from cno_analysis.simulate import compiled

    p = DEFAULT
    n = 300
    q = random_state(n, 6.0, seed=12)
    so, rot = no_obstacle(n)
    ref3 = MOVING_REF3
    want = CompiledBackend(make_par(p), n, threads=2).rk4(q, 0.01, ref3, so, rot)[0].copy()
    scalar = compiled.generate_source().replace("#define CNO_PAIR_V2 1", "#define CNO_PAIR_V2 0")
    for flags in (compiled.CFLAGS + compiled.OPENMP, compiled.CFLAGS):
        lib = compiled.CompiledKernels(
            compiled._build_with(scalar, compiled.find_compiler(), flags))
        assert lib.set_lanes(True) == 1  # the scalar build has no vector kernel
        assert lib.set_stage_lanes(True) == 1
        monkeypatch.setattr(compiled, "load", lambda lib=lib: lib)
        got = CompiledBackend(make_par(p), n, threads=2).rk4(q, 0.01, ref3, so, rot)[0]
        monkeypatch.undo()
        assert _rel(got, want) < tol.COMPILED_VS_CASADI


def test_colliding_pairs_listed_by_the_scan_equal_brute_force():
    """The compiled backend lists, with near2, the pairs closer than 2 robot_radius found in its
    neighbour scan (the run's collision count): the same keys as a brute-force search over all
    pairs at the state of the call, for rk4 (its start) and rhs, whatever the thread count
    (a thread count lower than the previous call's leaves no stale entries)."""
    from scipy.spatial.distance import pdist

    p = DEFAULT
    collide = 0.3
    for n, side, seed in ((400, 3.0, 31), (57, 0.4, 32), (1, 1.0, 33)):
        q = random_state(n, side, seed)
        so, rot = no_obstacle(n)
        i, j = np.triu_indices(n, k=1)
        want = np.sort((i * n + j)[pdist(q[:, :2]) < collide]) if n > 1 else np.zeros(0)
        be = CompiledBackend(make_par(p), n, threads=3, collide=collide)
        be.rk4(q, 0.01, np.zeros((3, 4)), so, rot)
        assert np.array_equal(be.collisions(), want)
        for threads in (2, 1):
            be.threads = threads
            be.rhs(q, np.zeros(4), so, rot)
            assert np.array_equal(be.collisions(), want)
        q2 = random_state(n, side, seed + 100)   # a later call replaces the list
        be.rk4(q2, 0.01, np.zeros((3, 4)), so, rot)
        i2 = pdist(q2[:, :2]) < collide if n > 1 else np.zeros(0, bool)
        assert np.array_equal(be.collisions(), np.sort((i * n + j)[i2]) if n > 1 else want)
    assert CompiledBackend(make_par(p), 5, threads=1).collisions() is None


def test_final_nearest_distances_from_near2_equal_the_k_d_tree():
    """The run's final nearest-neighbour distances come from the backend's near2 where it is
    exact (below the cell radius) and from a k-d tree for the other robots: the same values as
    a k-d tree for everyone, including isolated robots and a swarm where nobody is within the
    radius."""
    from cno_analysis.simulate.metrics import exact_nearest

    p = DEFAULT
    exact_seen = far_seen = 0
    # (dense; sparse: a few robots looked up directly; 2000 isolated ones: by the k-d tree)
    for n, side, seed in ((500, 8.0, 41), (40, 60.0, 42), (2, 0.5, 43), (3, 50.0, 44),
                          (2000, 3000.0, 45)):
        q = random_state(n, side, seed)
        so, rot = no_obstacle(n)
        cell = 2.0
        near2 = CompiledBackend(make_par(p), n, threads=2, cell=cell).rhs(
            q, np.zeros(4), so, rot)[3]
        got = exact_nearest(q, near2, cell * cell)
        want = exact_nearest(q)
        np.testing.assert_allclose(got, want, rtol=1e-15, atol=0)
        exact_seen += int(np.sum(near2 < cell * cell))
        far_seen += int(np.sum(~(near2 < cell * cell)))
    assert exact_seen > 500 and far_seen >= 1000   # every path taken
