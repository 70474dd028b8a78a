"""Regression pins: numbers the toolkit produced on the paper's Fig. 5 set, kept in one place.

A pin alone only says "the code still gives what it gave". Each pin here is also backed by an
independent computation: scipy's BFGS on Phi of (eq. 10) typed out in numpy below (pull to a
fixed reference plus the pair potential u(r) = c_r exp(-r^2/l_r) - c_a exp(-r^2/l_a) within the
sensing distance), from seeded random starts, with every end point checked to be a minimum by
its finite-difference Hessian. The pinned spacings must be minima that BFGS finds too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from cno_analysis.check import PROVIDERS, run_check
from cno_analysis.params import DEFAULT

#: Fig. 5 set (c_a = l_a = c_r = 1, l_r = 0.1, s_d = 2, alpha1 = 0.5, robot_radius = 0.05):
#: N -> (min spacing of the lowest-Phi rest formation, tightest rest formation found).
PINNED_SPACINGS = {20: (0.14913, None), 24: (0.12704, 0.0993), 30: (0.10682, 0.0979)}
#: The first N of the scalability curve's sample whose rest formation is below 2 robot_radius.
PINNED_FIRST_UNSAFE_N = 30
#: Spacings are compared to 5e-4: the solvers stop at gradient tolerances (~1e-8 relative)
#: that move a spacing by far less; 5e-4 is below the gap between distinct minima (>= 3e-3).
SPACING_ATOL = 5e-4
#: Seeded random starts of the independent BFGS search per N (enough to reach both formations
#: at N = 24 and 30 on the Fig. 5 set: measured 20 starts, each minimum reached several times).
BFGS_STARTS = 20


def _phi_numpy(x, n, pot, alpha1):
    """Phi of (eq. 10) with P_r = 0 and its gradient, typed out independently of the model."""
    P = x.reshape(n, 2)
    d = P[:, None, :] - P[None, :, :]
    r2 = (d ** 2).sum(-1)
    iu = np.triu_indices(n, 1)
    sensed = r2[iu] < pot.sensing_distance ** 2
    er, ea = np.exp(-r2[iu] / pot.l_r), np.exp(-r2[iu] / pot.l_a)
    value = (P ** 2).sum() / (2 * alpha1) + ((pot.c_r * er - pot.c_a * ea) * sensed).sum()
    G = np.zeros((n, n))
    G[iu] = (-pot.c_r / pot.l_r * er + pot.c_a / pot.l_a * ea) * sensed   # du / d(r^2)
    G = G + G.T
    grad = P / alpha1 + 2.0 * (G[:, :, None] * d).sum(1)
    return value, grad.ravel()


def _min_spacing(x, n):
    P = x.reshape(n, 2)
    r = np.sqrt(((P[:, None] - P[None]) ** 2).sum(-1))
    r[np.diag_indices(n)] = np.inf
    return float(r.min())


def _is_minimum(x, n, pot, alpha1) -> bool:
    """No Hessian eigenvalue below -1e-6 beyond the (absent, P_r fixed) rigid modes."""
    h = 1e-6
    H = np.empty((2 * n, 2 * n))
    for k in range(2 * n):
        e = np.zeros(2 * n)
        e[k] = h
        H[k] = (_phi_numpy(x + e, n, pot, alpha1)[1] - _phi_numpy(x - e, n, pot, alpha1)[1]) / (2 * h)
    return bool(np.linalg.eigvalsh(0.5 * (H + H.T)).min() > -1e-6)


def _bfgs_minima(n):
    """Distinct minima (phi, min spacing) BFGS reaches from BFGS_STARTS seeded random starts."""
    pot, alpha1 = DEFAULT.potential, DEFAULT.formation.alpha1
    rng = np.random.default_rng(20261225)
    found = {}
    for _ in range(BFGS_STARTS):
        res = minimize(_phi_numpy, rng.uniform(-0.4, 0.4, 2 * n), args=(n, pot, alpha1),
                       jac=True, method="BFGS", options={"gtol": 1e-9})
        if _is_minimum(res.x, n, pot, alpha1):
            found[round(res.fun, 5)] = _min_spacing(res.x, n)
    return sorted(found.items())


@pytest.fixture(scope="module")
def formation_sections():
    """check's formation and scalability sections of the Fig. 5 set at each pinned N."""
    providers = [p for p in PROVIDERS if p[0] in ("formation", "scalability")]
    return {n: run_check(DEFAULT.replace(formation={"n_robots": n}), providers=providers).sections
            for n in PINNED_SPACINGS}


@pytest.mark.parametrize("n", sorted(PINNED_SPACINGS))
def test_pinned_spacings_are_minima_bfgs_finds(formation_sections, n):
    lowest, tightest = PINNED_SPACINGS[n]
    f = formation_sections[n]["formation"]
    assert f["min_spacing"] == pytest.approx(lowest, abs=SPACING_ATOL)
    if tightest is not None:
        assert f["worst_found_min_spacing"] == pytest.approx(tightest, abs=SPACING_ATOL)
    minima = _bfgs_minima(n)
    # the lowest-Phi minimum BFGS finds is the toolkit's lowest one
    assert minima[0][1] == pytest.approx(lowest, abs=SPACING_ATOL), minima
    spacings = [s for _, s in minima]
    if tightest is not None:
        assert any(math.isclose(s, tightest, abs_tol=SPACING_ATOL) for s in spacings), minima


def test_pinned_first_unsafe_n(formation_sections):
    """The curve's first sampled N below 2 robot_radius = 0.1 is 30, where BFGS finds a rest
    formation 0.0979 apart; every sampled N before it has its curve spacing above 0.1."""
    s = formation_sections[30]["scalability"]
    assert s["first_unsafe_n"] == PINNED_FIRST_UNSAFE_N
    need = 2 * DEFAULT.formation.robot_radius
    assert min(sp for _, sp in _bfgs_minima(30)) < need
