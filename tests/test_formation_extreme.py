"""The formation solver's convergence test at extreme strengths and lengths.

Reference, by hand in numpy (``proofs/formation.md``): Phi = sum_i |P_i - P_r|^2 / (2 alpha1)
+ sum_{sensed pairs} u(|P_i - P_j|), u = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a}, so
grad_i Phi = (P_i - P_r) / alpha1 + sum_{j sensed} w_ij (P_i - P_j) with
w = u'(r) / r = 2 (c_a/l_a) e^{-r^2/l_a} - 2 (c_r/l_r) e^{-r^2/l_r}, and the force scale of
:class:`~cno_analysis.formation.phi.PhiTerms` is max_i (|P_i - P_r| / alpha1 + sum_j |w_ij| r_ij).

Regression: with c_a = c_r = 1e300, |f|^2 overflowed in the force scale, the tolerance
GRAD_RTOL * force_scale was inf, and a point with residual 6e300 counted as converged (so
``formation.safe_separation`` passed on a non-equilibrium). At l ~ 1e-300 the Hessian
overflowed and the shifted Cholesky printed numpy's "invalid value encountered in add".
"""

from __future__ import annotations

import math
import sys
import warnings

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from cno_analysis.formation import equilibrium as eqm
from cno_analysis.formation import local, phi
from cno_analysis.params import DEFAULT, PotentialParams, from_dict

EPS = sys.float_info.epsilon
HUGE = from_dict({"potential": {"c_a": 1e300, "c_r": 1e300}}).potential
TINY_LENGTHS = from_dict({"potential": {"l_a": 1e-300, "l_r": 1e-301, "c_r": 100.0, "c_a": 1.0,
                                        "sensing_distance": 1e-149}}).potential


def by_hand(P, pot, alpha1, ref=(0.0, 0.0)):
    """(grad Phi (N, 2), force scale) in numpy, from the formula in the module docstring."""
    P = np.asarray(P, dtype=float)
    dev = P - np.asarray(ref, dtype=float)
    d = P[:, None, :] - P[None, :, :]
    r = np.hypot(d[..., 0], d[..., 1])
    sensed = (r < pot.sensing_distance) & ~np.eye(len(P), dtype=bool)
    w_a = 2 * (pot.c_a / pot.l_a) * np.exp(-r * r / pot.l_a)
    w_r = 2 * (pot.c_r / pot.l_r) * np.exp(-r * r / pot.l_r)
    w = np.where(sensed, w_a - w_r, 0.0)
    grad = dev / alpha1 + np.einsum("ij,ijk->ik", w, d)
    scale = np.hypot(dev[:, 0], dev[:, 1]) / alpha1 + np.sum(np.abs(w) * r, axis=1)
    return grad, float(np.max(scale))


def assert_stationary(P, pot, alpha1, tolerance):
    """||grad Phi||_inf by hand within the reported tolerance, up to the hand computation's own
    rounding (N terms of size <= the force scale: <= 4 N eps of it)."""
    grad, scale = by_hand(P, pot, alpha1)
    assert math.isfinite(tolerance)
    assert float(np.max(np.abs(grad))) <= tolerance + 4 * len(P) * EPS * scale
    return grad, scale


@pytest.mark.parametrize("backend", ["compiled", "casadi"])
def test_force_scale_at_strengths_of_1e300_is_finite_and_matches_by_hand(backend):
    P = np.random.default_rng(3).uniform(-0.4, 0.4, size=(6, 2))
    t = phi.phi_terms(P, HUGE, 0.5, backend=backend)
    grad, scale = by_hand(P, HUGE, 0.5)
    assert 1e300 < scale < 1e303
    # the same sums in another order: a few eps per term, N = 6 terms
    assert t.force_scale == pytest.approx(scale, rel=1e-13)
    assert t.tolerance() == pytest.approx(phi.GRAD_RTOL * scale, rel=1e-13)
    np.testing.assert_allclose(t.gradient.reshape(-1, 2), grad, rtol=0, atol=1e-13 * scale)


def test_within_tolerance_rejects_every_non_finite_value():
    assert phi.within_tolerance(1.0, 2.0)
    for res, tol in [(6e300, math.inf), (math.inf, math.inf), (math.nan, 1.0), (1.0, math.nan),
                     (math.inf, 1.0)]:
        assert not phi.within_tolerance(res, tol)


def test_an_infinite_tolerance_never_counts_as_converged(monkeypatch):
    monkeypatch.setattr(phi.PhiTerms, "tolerance", lambda self, rtol=None: math.inf)
    start = np.array([[-0.3, 0.0], [0.3, 0.0], [0.0, 0.4]])
    for pot in (DEFAULT.potential, DEFAULT.replace(potential={"sensing_distance": 0.5}).potential):
        m = local.minimize_phi(start, pot, 0.5, max_iter=20)
        assert m.status == phi.NOT_CONVERGED


def test_equilibrium_at_strengths_of_1e300_is_a_stationary_point_by_hand():
    eq = eqm.solve_equilibrium(HUGE, 5, 0.5, seed=0)
    assert eq.status == phi.CONVERGED
    grad, scale = assert_stationary(eq.positions, HUGE, 0.5, eq.tolerance)
    assert eq.tolerance == pytest.approx(phi.GRAD_RTOL * scale, rel=1e-10)
    assert 1e290 < eq.tolerance < 1e295      # 1e-8 of forces ~1e301, not inf


def test_overflowing_hessian_at_tiny_lengths_gives_no_numpy_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")       # docs/interface.md s. 6
        eq = eqm.solve_equilibrium(TINY_LENGTHS, 5, 0.5, seed=0, n_starts=4)
    if eq.status == phi.CONVERGED:
        assert_stationary(eq.positions, TINY_LENGTHS, 0.5, eq.tolerance)


@settings(max_examples=20)
@given(st.floats(-300.0, 300.0), st.floats(-1.0, 1.0), st.sampled_from([math.inf, 2.0]))
@example(300.0, 0.0, 2.0)          # the audit's set
@example(299.0, 1.0, math.inf)
@example(-300.0, -1.0, 2.0)
def test_converged_means_stationary_by_hand_over_the_strength_range(e_c, e_ratio, s_d):
    """Strengths from 1e-300 to 1e300 (the Fig. 5 lengths): a converged local solve is a rest
    point of Phi by the independent gradient, with a finite tolerance."""
    c_a = 10.0 ** e_c
    pot = PotentialParams(c_a=c_a, l_a=1.0, c_r=min(c_a * 10.0 ** e_ratio, 1e300), l_r=0.1,
                          sensing_distance=s_d)
    start = np.random.default_rng(7).uniform(-0.6, 0.6, size=(4, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = local.minimize_phi(start, pot, 0.5)
    if m.status == phi.CONVERGED and m.kind == "interior":
        assert_stationary(m.positions, pot, 0.5, m.tolerance)
    if not (math.isfinite(m.tolerance) and math.isfinite(m.residual)):
        assert m.status == phi.NOT_CONVERGED
