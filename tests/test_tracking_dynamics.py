"""Error dynamics from the CasADi model against the closed forms of proofs/tracking.md (s. 1)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from cno_analysis.certify.polynomial import peval
from cno_analysis.model import symbolic as sym
from cno_analysis.tracking.error_dynamics import (POLY_FIT_ATOL, closed_loop, polar_polynomial_data,
                                                  polar_rates, robot_frame_error_dynamics)
from cno_analysis.tracking.tolerances import CLOSED_FORM_ATOL

angles = st.floats(-3.1, 3.1)
radii = st.floats(0.05, 5.0)
speeds = st.floats(-3.0, 3.0)
gains = st.floats(0.2, 20.0)


@given(radii, angles, speeds, speeds, gains, gains, angles)
def test_polar_rates_match_closed_form(rho, th, a, b, k, g, phi):
    # proofs/tracking.md s. 1: rho' = -g rho c^2 + a; dphi' = -k th (ff) or
    # -k th + g s c + b / rho (no ff); independent of the heading phi.
    s, c = math.sin(th), math.cos(th)
    r1, p1 = polar_rates(rho, th, a, b, k, g, 1.0, phi)
    r0, p0 = polar_rates(rho, th, a, b, k, g, 0.0, phi)
    scale = 1 + abs(k) + abs(g) * (1 + rho) + abs(b) / rho
    assert abs(r1 - (-g * rho * c * c + a)) <= CLOSED_FORM_ATOL * scale
    assert abs(r0 - (-g * rho * c * c + a)) <= CLOSED_FORM_ATOL * scale
    assert abs(p1 - (-k * th)) <= CLOSED_FORM_ATOL * scale
    assert abs(p0 - (-k * th + g * s * c + b / rho)) <= CLOSED_FORM_ATOL * scale


@given(radii, angles, speeds, speeds, gains, gains, angles, st.sampled_from([0.0, 1.0]))
def test_robot_frame_matches_closed_form_and_polar(rho, th, u1, u2, k, g, phi, ff):
    # x_r' = u1 - v + w y_r, y_r' = u2 - w x_r with v, w of the law (eq. 4); and the chain rule
    # d/dt (rho cos th, rho sin th) from the polar rates.
    e = np.array([rho * math.cos(th), rho * math.sin(th)])
    out = np.asarray(robot_frame_error_dynamics()(e, [u1, u2], [k, g], ff, phi)).ravel()
    R = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    law = sym.tracking_law()(q=[0, 0, phi], P_d=R @ e, P_d_dot=R @ [u1, u2], gains=[k, g],
                             feedforward=ff)
    v, w = float(law["v"]), float(law["w"])
    expect = np.array([u1 - v + w * e[1], u2 - w * e[0]])
    scale = 1 + (abs(k) + abs(g)) * (1 + rho) + (abs(u1) + abs(u2)) * (1 + 1 / rho)
    assert np.max(np.abs(out - expect)) <= CLOSED_FORM_ATOL * scale
    # polar: the target velocity in the bearing frame
    u_par = u1 * math.cos(th) + u2 * math.sin(th)
    u_perp = -u1 * math.sin(th) + u2 * math.cos(th)
    rd, pd = polar_rates(rho, th, u_par, u_perp, k, g, ff)
    chain = np.array([rd * math.cos(th) - rho * math.sin(th) * pd,
                      rd * math.sin(th) + rho * math.cos(th) * pd])
    assert np.max(np.abs(out - chain)) <= CLOSED_FORM_ATOL * scale * 10


@pytest.mark.parametrize("k,g", [(5.0, 5.0), (2.0, 7.5), (0.5, 40.0)])
@pytest.mark.parametrize("ff", [1.0, 0.0])
def test_polynomial_data_reproduces_casadi_and_closed_form(k, g, ff):
    data = polar_polynomial_data(k, g, ff)
    assert data.residual <= POLY_FIT_ATOL
    # independent points, not the fit's
    rng = np.random.default_rng(7)
    rho, th = rng.uniform(0.1, 4, 300), rng.uniform(-math.pi, math.pi, 300)
    a, b = rng.uniform(-3, 3, 300), rng.uniform(-3, 3, 300)
    X = np.column_stack([rho, np.sin(th), np.cos(th), th, a, b])
    rd, pd = polar_rates(rho, th, a, b, k, g, ff)
    assert np.max(np.abs(peval(data.F, X) - rd)) <= POLY_FIT_ATOL
    assert np.max(np.abs(peval(data.G, X) - rho * pd)) <= POLY_FIT_ATOL
    # the closed form (basis unique modulo s^2 + c^2 = 1: c^2 = 1 - s^2)
    F = {(1, 0, 0, 0, 0, 0): -g, (1, 2, 0, 0, 0, 0): g, (0, 0, 0, 0, 1, 0): 1.0}
    G = {(1, 0, 0, 1, 0, 0): -k}
    if not ff:
        G.update({(1, 1, 1, 0, 0, 0): g, (0, 0, 0, 0, 0, 1): 1.0})
    for got, want in ((data.F, F), (data.G, G)):
        assert set(got) == set(want)
        for m in want:
            assert abs(got[m] - want[m]) <= POLY_FIT_ATOL * max(1.0, abs(want[m]))


def test_exact_feedforward_heading_decays_exponentially():
    # dphi(t) = dphi(0) e^{-k t} whatever the target does (proofs/tracking.md s. 1);
    # integrate the world closed loop (CasADi) with a wiggling target by solve_ivp.
    k, g = 3.0, 4.0
    f = closed_loop()

    def target(t):
        return (np.array([math.cos(2 * t), 0.5 * math.sin(3 * t)]),
                np.array([-2 * math.sin(2 * t), 1.5 * math.cos(3 * t)]))

    def rhs(t, q):
        P, Pd = target(t)
        return np.asarray(f(q, P, Pd, [k, g], 1.0)[0]).ravel()

    q0 = np.array([-1.0, 0.3, 2.5])
    th0 = float(f(q0, *target(0.0), [k, g], 1.0)[2])
    ts = np.linspace(0, 2.0, 21)
    sol = solve_ivp(rhs, (0, 2.0), q0, t_eval=ts, rtol=1e-11, atol=1e-13, method="DOP853")
    th = np.array([float(f(sol.y[:, i], *target(t), [k, g], 1.0)[2]) for i, t in enumerate(ts)])
    np.testing.assert_allclose(th, th0 * np.exp(-k * ts), atol=1e-8)
