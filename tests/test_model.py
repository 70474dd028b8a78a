"""The CasADi model against plain numpy formulas typed here as the independent reference."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cno_analysis.model import numeric as num
from cno_analysis.model import symbolic as sym
from cno_analysis.params import DEFAULT, PotentialParams

from .strategies import potentials

# Central differences with step h have truncation error O(h^2 f''') and rounding O(eps/h);
# h = 1e-6 balances them at ~1e-10 relative for these O(1)-curvature Gaussians.
FD_STEP = 1e-6
FD_RTOL = 1e-7
# Closed-form vs AD evaluation of the same smooth expression: a few ulps of O(1) numbers.
EXPR_RTOL = 1e-12


def u_reference(d, c_a, l_a, c_r, l_r):
    """u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a}: the potential consistent with eq. 7."""
    r2 = np.sum(np.asarray(d) ** 2, axis=-1)
    return c_r * np.exp(-r2 / l_r) - c_a * np.exp(-r2 / l_a)


def f_eq7_reference(d, c_a, l_a, c_r, l_r):
    """Eq. 7's summand as printed in the paper."""
    d = np.asarray(d, dtype=float)
    r2 = np.sum(d ** 2, axis=-1, keepdims=True)
    return (-2 * c_a / l_a * np.exp(-r2 / l_a) + 2 * c_r / l_r * np.exp(-r2 / l_r)) * d


@given(potentials(), st.floats(-2, 2), st.floats(-2, 2))
def test_pair_force_is_eq7_and_minus_gradient_by_finite_differences(pot, x, y):
    d = np.array([x, y])
    f, jac = num.pair_force_batch(d[None, :], pot)
    theta = (pot.c_a, pot.l_a, pot.c_r, pot.l_r)
    np.testing.assert_allclose(f[0], f_eq7_reference(d, *theta), rtol=EXPR_RTOL, atol=1e-14)
    # -grad u by central differences of the independent numpy potential
    fd = np.zeros(2)
    for k in range(2):
        e = np.zeros(2)
        e[k] = FD_STEP
        fd[k] = -(u_reference(d + e, *theta) - u_reference(d - e, *theta)) / (2 * FD_STEP)
    scale = max(np.abs(fd).max(), 1e-3)
    assert np.abs(f[0] - fd).max() <= FD_RTOL * scale * 10
    # Jacobian three ways: CasADi, finite differences of eq. 7, symmetry
    jfd = np.zeros((2, 2))
    for k in range(2):
        e = np.zeros(2)
        e[k] = FD_STEP
        jfd[:, k] = (f_eq7_reference(d + e, *theta) - f_eq7_reference(d - e, *theta)) / (2 * FD_STEP)
    jscale = max(np.abs(jfd).max(), 1e-2)
    assert np.abs(jac[0] - jfd).max() <= 1e-5 * jscale
    np.testing.assert_allclose(jac[0], jac[0].T, atol=1e-14)


def test_radial_profile_derivatives_match_finite_differences():
    pot = DEFAULT.potential
    r = np.linspace(0.05, 2.5, 50)
    u, du, d2u = num.radial(r, pot)
    np.testing.assert_allclose(u, u_reference(np.c_[r, 0 * r], 1.0, 1.0, 1.0, 0.1), rtol=EXPR_RTOL)
    up, dup, _ = num.radial(r + FD_STEP, pot)
    um, dum, _ = num.radial(r - FD_STEP, pot)
    np.testing.assert_allclose(du, (up - um) / (2 * FD_STEP), rtol=FD_RTOL, atol=1e-9)
    np.testing.assert_allclose(d2u, (dup - dum) / (2 * FD_STEP), rtol=FD_RTOL, atol=1e-8)


def _random_formation(rng, n):
    return rng.uniform(-1.5, 1.5, size=(n, 2))


@pytest.mark.parametrize("s_d", [math.inf, 0.9])
def test_n_robot_force_invariances_and_zero_net_force(s_d):
    pot = PotentialParams(1.0, 1.0, 1.0, 0.1, s_d)
    rng = np.random.default_rng(3)
    P = _random_formation(rng, 7)
    F = num.n_robot_force(P, pot)
    # Newton's third law for symmetric sensing: internal forces sum to zero.
    assert np.abs(F.sum(axis=0)).max() <= 1e-13
    # Translation invariance
    np.testing.assert_allclose(num.n_robot_force(P + [3.0, -2.0], pot), F, atol=1e-13)
    # Rotation equivariance: F(RP) = R F(P)
    a = 0.7
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    np.testing.assert_allclose(num.n_robot_force(P @ R.T, pot), F @ R.T, atol=1e-13)
    # Permutation equivariance
    perm = rng.permutation(7)
    np.testing.assert_allclose(num.n_robot_force(P[perm], pot), F[perm], atol=1e-13)


def test_n_robot_force_against_all_pairs_numpy_and_cutoff():
    pot = PotentialParams(1.0, 1.0, 1.0, 0.1, 0.9)
    rng = np.random.default_rng(5)
    P = _random_formation(rng, 6)
    expected = np.zeros_like(P)
    for i in range(6):
        for j in range(6):
            d = P[i] - P[j]
            if i != j and np.hypot(*d) < pot.sensing_distance:
                expected[i] += f_eq7_reference(d, 1.0, 1.0, 1.0, 0.1)
    np.testing.assert_allclose(num.n_robot_force(P, pot), expected, rtol=EXPR_RTOL, atol=1e-14)


def test_n_robot_energy_gradient_is_minus_force():
    pot = PotentialParams(1.0, 1.0, 1.0, 0.1, math.inf)
    P = _random_formation(np.random.default_rng(7), 5)
    F = num.n_robot_force(P, pot)
    for i in range(5):
        for k in range(2):
            Pp, Pm = P.copy(), P.copy()
            Pp[i, k] += FD_STEP
            Pm[i, k] -= FD_STEP
            g = (num.n_robot_energy(Pp, pot) - num.n_robot_energy(Pm, pot)) / (2 * FD_STEP)
            assert abs(-g - F[i, k]) <= 1e-7 * max(1.0, abs(F[i, k]))


def test_unicycle_and_desired_point():
    q_dot = np.asarray(sym.unicycle()([0.0, 0.0, 0.3], 2.0, -1.0)).ravel()
    np.testing.assert_allclose(q_dot, [2 * math.cos(0.3), 2 * math.sin(0.3), -1.0], rtol=1e-15)
    # eq. 10 with s_o = 1: P_r + alpha1 F + alpha2 P_o
    P_d = np.asarray(sym.desired_point()([1, 2], [0.5, -1], 1, [2, 2], 0.5, 0.25)).ravel()
    np.testing.assert_allclose(P_d, [1 + 0.25 + 0.5, 2 - 0.5 + 0.5])


def test_tracking_law_phi_d_dot_is_the_time_derivative_of_the_bearing():
    """phi_d_dot against a finite difference of atan2 along the motion it assumes."""
    law = sym.tracking_law()
    q = np.array([0.2, -0.1, 0.4])
    P_d = np.array([1.0, 0.7])
    P_d_dot = np.array([0.3, -0.8])
    v, w, rho, dphi, phi_d, phi_d_dot = (float(x) for x in law(q, P_d, P_d_dot, [5.0, 2.0], 1))
    assert rho == pytest.approx(math.hypot(0.8, 0.8))
    assert v == pytest.approx(2.0 * rho * math.cos(dphi))
    h = 1e-6

    def bearing(t):
        pos = q[:2] + t * v * np.array([math.cos(q[2]), math.sin(q[2])])
        tgt = P_d + t * P_d_dot
        return math.atan2(tgt[1] - pos[1], tgt[0] - pos[0])

    assert phi_d_dot == pytest.approx((bearing(h) - bearing(-h)) / (2 * h), rel=1e-7)
    assert w == pytest.approx(5.0 * dphi + phi_d_dot)
    w_none = float(law(q, P_d, P_d_dot, [5.0, 2.0], 0)[1])
    assert w_none == pytest.approx(5.0 * dphi)


def test_tracking_law_at_the_target_holds_the_heading():
    out = [float(x) for x in sym.tracking_law()([1.0, 1.0, 0.3], [1.0, 1.0], [0.5, 0.5], [5, 5], 1)]
    v, w, rho, dphi, phi_d, phi_d_dot = out
    assert (v, w, rho, dphi, phi_d_dot) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert phi_d == 0.3


def test_dphi_is_wrapped():
    dphi = float(sym.tracking_law()([0, 0, 3.0], [-1.0, -0.1], [0, 0], [1, 1], 1)[3])
    expected = math.atan2(math.sin(math.atan2(-0.1, -1.0) - 3.0), math.cos(math.atan2(-0.1, -1.0) - 3.0))
    assert -math.pi < dphi <= math.pi
    assert dphi == pytest.approx(expected)


def test_functions_have_named_inputs_and_outputs():
    f = sym.pair_force()
    assert f.name_in() == ["d", "potential"] and f.name_out() == ["f", "jacobian"]
    assert sym.tracking_law().name_out() == ["v", "w", "rho", "dphi", "phi_d", "phi_d_dot"]
    assert isinstance(sym.n_robot_force(3), ca.Function)
