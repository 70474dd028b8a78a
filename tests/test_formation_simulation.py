"""Analytic vs simulated spacing (issue 4, item 7): the simulator is the independent witness.

The simulator (cno_analysis.simulate) integrates the unicycles (eq. 3) under the tracking law
(eq. 4) toward P_d of (eq. 10); the equilibrium comes from minimising Phi
(cno_analysis.formation). They share only the CasADi pair Functions.
"""

from __future__ import annotations

import numpy as np
import pytest

from cno_analysis.params import DEFAULT
from cno_analysis.testing.spacing import (assert_spacing_matches_simulation,
                                          compare_spacing_with_simulation)

#: Issue 4: N = 2, 3, 4 final spacing matches the equilibrium to 1e-3 (observed ~1e-11: the
#: runs are at rest to rounding after 20 s since the slowest mode decays at gamma alpha1 2 = 5/s).
SMALL_N_ATOL = 1e-3
#: Issue 4: N = 20, 50 median nearest-neighbour spacing within 5%.
MEDIAN_RTOL = 0.05

#: dt = 0.005 keeps RK4 stable: the stiffest mode rate gamma alpha1 lambda_max(Hessian)
#: = 5 * 0.5 * 100 = 250/s for the Fig. 5 set at N = 20, times dt = 1.25 < 2.78.
BASE = DEFAULT.replace(scenario={"dt": 0.005, "duration": 30.0, "seed": 1,
                                 "initial_region": [-1.5, 1.5, -1.5, 1.5]})
#: Fig. 5 potential: catastrophic (c_r l_r = 0.1 < c_a l_a = 1; proofs/scalability.md).
CATASTROPHIC = BASE
#: H-stable (c_r l_r = 1.5 >= c_a l_a = 1), s_d = 6 where the force is ~3e-15.
SCALABLE = BASE.replace(potential={"c_a": 1.0, "l_a": 1.0, "c_r": 3.0, "l_r": 0.5,
                                   "sensing_distance": 6.0})


@pytest.mark.parametrize("n", [2, 3, 4])
def test_small_n_final_spacing_matches_equilibrium(n):
    rng = np.random.default_rng(n)
    init = [(float(x), float(y), float(p)) for x, y, p in
            zip(rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-3, 3, n))]
    p = BASE.replace(scenario={"initial_state": init, "duration": 20.0})
    c = assert_spacing_matches_simulation(p, atol=SMALL_N_ATOL, n_starts=2)
    assert c.max_pair_distance_error <= SMALL_N_ATOL
    assert c.equilibrium_status == "converged"


@pytest.mark.parametrize("params,n", [(SCALABLE, 20), (SCALABLE, 50), (CATASTROPHIC, 20)])
def test_nearest_spacing_distribution_matches(params, n):
    c = assert_spacing_matches_simulation(params, n_robots=n, rtol=MEDIAN_RTOL, n_starts=1)
    assert c.median_relative_error <= MEDIAN_RTOL


def rms_radius(P, ref=(0.0, 0.0)):
    return float(np.sqrt(np.mean(np.sum((P - np.asarray(ref)) ** 2, axis=1))))


#: Collapsed clusters: the pull plus the quadratic part of the interaction fix the moment of
#: inertia, so the RMS radius is pinned where the nearest spacing is not; 2% covers the
#: spread seen across local minima (~0.5%).
RMS_RTOL = 0.02
#: Spread of Phi over the local minima of that family. 1e-5 (the bound first written here) was
#: the spread of the minima one solver happened to reach (trust-krylov: 7e-6), not a property
#: of Phi: from the second start of this test the Newton solver reaches Phi = -662.91396 against
#: -662.93907, 3.8e-5 relative, at a point whose projected Hessian has no negative eigenvalue
#: (a genuine local minimum; hessian_spectrum: 0 negative, smallest |lambda| 4e-8 of 250).
FAMILY_PHI_RTOL = 1e-4


def test_catastrophic_n50_equilibria_are_a_degenerate_family():
    """Fig. 5 set, N = 50: the collapsed cluster has a near-degenerate family of local minima
    (Phi equal to ~1e-4 relative, median nearest spacing 0.050-0.070 across starts), so the
    median is not a well-posed target there and the simulation drifts along the family. What is
    asserted: the simulation ends at the lowest equilibrium's energy (1e-5 relative), the
    minima found lie within FAMILY_PHI_RTOL of each other, and share the RMS radius."""
    from cno_analysis.formation import equilibrium as E
    from cno_analysis.simulate import simulate
    p = CATASTROPHIC.replace(formation={"n_robots": 50})
    sim = simulate(p)
    P = sim.state[-1, :, :2]
    phi_sim = E.phi_terms(P, p.potential, 0.5, hessian=False).value
    medians, radii, phis = [], [], []
    from cno_analysis.formation.search import compact_starts

    # compact random discs, as a swarm starts (the diverse starts of the search include
    # lattices at other scales, which all land in one corner of the family)
    for start in compact_starts(50, p.potential, 6, 7):   # 6 samples of the family
        m = E.minimize_phi(start, p.potential, 0.5)
        assert m.success, m.message
        medians.append(E.spacing_stats(m.positions).median_nearest_spacing)
        radii.append(rms_radius(m.positions))
        phis.append(m.phi)
    assert phi_sim == pytest.approx(min(phis), rel=1e-5)
    assert max(phis) - min(phis) < FAMILY_PHI_RTOL * abs(min(phis))   # the family is flat ...
    assert max(medians) / min(medians) > 1.05                  # ... but its spacing is not
    for r in radii:
        assert rms_radius(P) == pytest.approx(r, rel=RMS_RTOL)


def test_helper_raises_with_the_numbers():
    """A deliberately wrong tolerance must fail and say why (the helper can fail)."""
    with pytest.raises(AssertionError, match="median nearest spacing differs"):
        assert_spacing_matches_simulation(SCALABLE.replace(scenario={"duration": 1.0}),
                                          n_robots=20, rtol=1e-9, n_starts=1)


def test_simulation_rest_point_is_a_stationary_point_of_phi():
    """The gradient-flow argument (proofs/formation.md): the simulator's rest point has
    grad Phi ~ 0 (relative to the forces) and its speed ~ 0."""
    from cno_analysis.formation import equilibrium as E
    from cno_analysis.simulate import simulate
    p = SCALABLE.replace(formation={"n_robots": 20})
    sim = simulate(p)
    P = sim.state[-1, :, :2]
    t = E.phi_terms(P, p.potential, p.formation.alpha1, hessian=False)
    assert np.max(np.abs(t.gradient)) <= 1e-6 * t.force_scale
