"""Invariant-ellipsoid LMI (certify/lmi.py): closed forms, infeasible and tampered cases, and a
simulation that the ellipsoid really is invariant."""

import copy
import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cno_analysis.certify import lmi, validate
from cno_analysis.params import DEFAULT
from cno_analysis.status import INCONCLUSIVE, PASS
from cno_analysis.tracking.analysis import lmi_bounds

#: The LMI's optimum in alpha is found by golden section to ~1e-3 relative of the bracket; the
#: extent is flat near the optimum (quadratic), so 1e-5 relative.
EXTENT_RTOL = 1e-5


@pytest.mark.parametrize("a", [0.5, 5.0, 40.0])
def test_scalar_extent_is_one_over_a(a):
    # x' = -a x + w, |w| <= 1: the smallest invariant interval is |x| <= 1/a (alpha = a)
    r = lmi.smallest_invariant_ellipsoid([[-a]], [[1.0]], [[1.0]])
    assert r.status == PASS
    # the program's strict margin delta (max eig M <= -delta) moves the scalar optimum from
    # P = 1/a^2 to about (1 + delta/a)/a^2 + delta/a: extent relative shift delta (a + 1/a) / 2
    shift = lmi._PROGRAM_MARGIN * (a + 1 / a) / 2
    assert r.extent >= 1 / a
    assert r.extent == pytest.approx(1 / a, rel=EXTENT_RTOL + 1.5 * shift)


def test_non_hurwitz_is_inconclusive_and_solver_says_infeasible():
    r = lmi.smallest_invariant_ellipsoid(np.diag([-1.0, 0.2]), [[1.0], [1.0]], [[1.0, 0.0]])
    assert r.status == INCONCLUSIVE and r.extent is None
    assert "infeasible" in r.solver_status


def test_tampered_P_is_caught():
    A, B = np.array([[-1.0, 2.0], [0.0, -3.0]]), np.array([[0.0], [1.0]])
    r = lmi.smallest_invariant_ellipsoid(A, B, [[1.0, 0.0]])
    assert r.status == PASS
    assert validate.validate_invariant_ellipsoid(A, B, r.P, r.alpha, 1.0).status == PASS
    assert validate.validate_invariant_ellipsoid(A, B, 0.5 * r.P, r.alpha, 1.0).status == \
        INCONCLUSIVE


def test_ellipsoid_is_invariant_in_simulation():
    A, B = np.array([[-1.0, 2.0], [0.0, -3.0]]), np.array([[0.0], [1.0]])
    r = lmi.smallest_invariant_ellipsoid(A, B, [[1.0, 0.0]])
    Pinv = np.linalg.inv(r.P)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x0 = np.linalg.cholesky(r.P) @ rng.normal(size=2)
        x0 /= np.sqrt(x0 @ Pinv @ x0)            # on the boundary
        freq = rng.uniform(0.5, 5)
        sol = solve_ivp(lambda t, x: A @ x + B[:, 0] * np.sign(np.sin(freq * t + 1)),
                        (0, 10), x0, max_step=0.01)
        v = np.einsum("ij,jk,ki->i", sol.y.T, Pinv, sol.y)
        assert v.max() <= 1 + 1e-3


def test_tracking_lmi_with_feedforward_is_W_over_gamma():
    r = lmi_bounds(DEFAULT.tracking, 1.0)
    assert r["status"] == PASS
    assert r["d"] == pytest.approx(1.0 / DEFAULT.tracking.gamma, rel=EXTENT_RTOL)
    assert r["delta"] < 1e-3     # dphi is not driven by the target in the linearisation


def test_tracking_lmi_without_feedforward_is_local():
    tr = dataclasses.replace(DEFAULT.tracking, feedforward="none")
    r = lmi_bounds(tr, 1.0)
    assert r["status"] == PASS
    # linearised about trailing at W/2: its d is rho* plus the extent, at least W/gamma
    assert r["d"] >= 1.0 / tr.gamma * (1 - 1e-6)
