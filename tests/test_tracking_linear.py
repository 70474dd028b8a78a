"""Linearisation against finite differences and python-control (damp, c2d), and the largest
stable sample period against nonlinear sampled-data runs."""

import dataclasses

import numpy as np
import pytest

from cno_analysis.params import DEFAULT
from cno_analysis.tracking import linear
from cno_analysis.tracking.tolerances import EQUILIBRIUM_ATOL


def tracking(ff, k=5.0, g=5.0):
    return dataclasses.replace(DEFAULT.tracking, feedforward=ff, k=k, gamma=g)


def closed_rates(lin, tr, z):
    f = linear.relative_model()
    ut = np.array([lin.V, 0.0]) if lin.kind == "line" else np.array(
        [0.0, lin.V * np.sign(lin.omega)])
    ff = 1.0 if tr.feedforward == "exact" else 0.0
    law = f(z, [0, 0], ut, lin.omega, [tr.k, tr.gamma], ff)[1]
    return np.asarray(f(z, law, ut, lin.omega, [tr.k, tr.gamma], ff)[0]).ravel(), law, ut, ff


@pytest.mark.parametrize("ff", ["exact", "none"])
@pytest.mark.parametrize("omega", [0.0, 1.5, -3.0])
def test_linearisation_matches_central_differences(ff, omega):
    tr = tracking(ff, k=4.0, g=6.0)
    lin = linear.linearise(tr, 0.8, omega)
    assert lin.residual <= EQUILIBRIUM_ATOL
    h = 1e-6
    J = np.column_stack([(closed_rates(lin, tr, lin.z_star + h * e)[0]
                          - closed_rates(lin, tr, lin.z_star - h * e)[0]) / (2 * h)
                         for e in np.eye(3)])
    np.testing.assert_allclose(lin.A, J, atol=1e-7)
    # the steady error is the closed form's
    assert lin.rho_star == pytest.approx(
        0.8 / 6.0 if omega == 0 else linear.circle_steady_state(
            0.8, omega, 4.0, 6.0, ff == "exact").rho, rel=1e-10)


def test_feedforward_line_eigenvalues_are_minus_gains():
    # exact ff, line: rho and dphi decouple, rho' = -gamma drho, dphi' = -k dphi, and the
    # along-track heading mode; proofs/tracking.md s. 3
    lin = linear.linearise(tracking("exact", k=2.0, g=7.0), 1.0)
    ev = np.sort(lin.eigenvalues.real)
    assert np.all(np.abs(lin.eigenvalues.imag) < 1e-9)
    assert -7.0 == pytest.approx(ev[0], abs=1e-9)
    assert -2.0 == pytest.approx(ev[-1], abs=1e-9)
    assert lin.stable


@pytest.mark.parametrize("h", [0.013, 0.13, 0.9])
def test_zoh_matches_python_control_c2d(h):
    # the check computes the ZOH by the augmented expm; python-control's c2d is the cross-check
    import control

    lin = linear.linearise(tracking("none"), 1.0, 2.0)
    plant = control.ss(lin.A_p, lin.B_p, np.eye(3), np.zeros((3, 2)))
    d = control.c2d(plant, h, method="zoh")
    np.testing.assert_allclose(linear.sampled_closed_loop(lin, h),
                               np.asarray(d.A) + np.asarray(d.B) @ lin.K, atol=1e-12)


@pytest.mark.parametrize("ff", ["exact", "none"])
@pytest.mark.parametrize("omega", [0.0, 2.0])
def test_eigenvalues_and_damping_match_python_control(ff, omega):
    import control

    lin = linear.linearise(tracking(ff), 1.0, omega)
    wn, zeta, poles = control.damp(lin.sys, doprint=False)
    order = np.lexsort((poles.imag, poles.real))
    mine = np.lexsort((lin.eigenvalues.imag, lin.eigenvalues.real))
    np.testing.assert_allclose(lin.eigenvalues[mine], poles[order], atol=1e-10)
    np.testing.assert_allclose(lin.natural_frequency[mine], wn[order], atol=1e-10)
    np.testing.assert_allclose(lin.damping[mine], zeta[order], atol=1e-10)
    # the StateSpace is the closed loop with (rho, dphi) outputs
    np.testing.assert_allclose(np.asarray(lin.sys.A), lin.A)
    assert np.asarray(lin.sys.C).shape == (2, 3)


def _sampled_run(lin, tr, h, steps):
    """Nonlinear sampled-data loop: (v, w) from the sampled state, held for h (CVODES)."""
    import casadi as ca

    f = linear.relative_model()
    _, _, ut, ff = closed_rates(lin, tr, lin.z_star)
    x, held = ca.SX.sym("x", 3), ca.SX.sym("vw", 2)
    ode = f(x, held, ut, lin.omega, [tr.k, tr.gamma], ff)[0]
    step = ca.integrator("held", "cvodes", {"x": x, "p": held, "ode": ode}, 0.0, h,
                         {"abstol": 1e-12, "reltol": 1e-10})
    z = lin.z_star + np.array([0.01, -0.01, 0.01])
    for _ in range(steps):
        law = f(z, [0, 0], ut, lin.omega, [tr.k, tr.gamma], ff)[1]
        z = np.asarray(step(x0=z, p=law)["xf"]).ravel()
        if np.linalg.norm(z - lin.z_star) > 1.0:
            break
    return float(np.linalg.norm(z - lin.z_star))


@pytest.mark.parametrize("ff", ["exact", "none"])
def test_largest_stable_period_separates_nonlinear_sampled_runs(ff):
    tr = tracking(ff)
    lin = linear.linearise(tr, 1.0)
    hs = linear.max_stable_sample_period(lin)
    assert hs is not None
    assert np.max(np.abs(np.linalg.eigvals(linear.sampled_closed_loop(lin, 0.99 * hs)))) < 1
    assert np.max(np.abs(np.linalg.eigvals(linear.sampled_closed_loop(lin, 1.01 * hs)))) > 1
    assert _sampled_run(lin, tr, 0.9 * hs, 150) < 1e-4        # perturbation 1.7e-2 decays
    assert _sampled_run(lin, tr, 1.1 * hs, 150) > 1e-1        # and grows


def test_no_steady_state_is_an_error():
    with pytest.raises(ValueError, match="no steady state"):
        linear.linearise(tracking("none"), 1.0, 20.0)
