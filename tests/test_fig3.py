"""Fig. 3 basin map against an independent minimisation.

Reference: scipy's BFGS on V(P) = sum_j u(|P - P_j|) over the three fixed neighbours of
Fig. 3 (Sec. 3.1), u typed out by hand here (all three are within s_d near the end point).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from cno_analysis.formation import fig3
from cno_analysis.params import DEFAULT

FIG5 = DEFAULT.potential
#: BFGS with gtol 1e-12 on a well-conditioned 2-D minimum (Hessian eigenvalues ~9, ~11).
BFGS_ATOL = 1e-8


def V(p, pot=FIG5):
    d = p[None, :] - fig3.NEIGHBOURS
    r2 = np.sum(d * d, axis=1)
    return float(np.sum(pot.c_r * np.exp(-r2 / pot.l_r) - pot.c_a * np.exp(-r2 / pot.l_a)))


@pytest.fixture(scope="module")
def bmap():
    return fig3.basin_map(FIG5, 5, 5)


def test_every_moving_start_reaches_one_minimum(bmap):
    assert bmap.status == "pass", bmap.message
    assert len(bmap.endpoints) == 1 and bmap.stuck == 0
    e = bmap.endpoints[0]
    assert e.count == 25 and e.minimum and e.residual < fig3.FIG3_GRAD_TOL


def test_end_point_matches_bfgs(bmap):
    e = bmap.endpoints[0]
    ref = minimize(V, np.array([0.6, -0.6]), method="BFGS", options={"gtol": 1e-12})
    np.testing.assert_allclose(e.point, ref.x, atol=BFGS_ATOL)
    # mirror symmetry of the neighbours about y = -x puts it on that diagonal
    assert e.point[0] == pytest.approx(-e.point[1], abs=BFGS_ATOL)


def test_paper_point_is_not_reached(bmap):
    """The paper says "(0.5, 0.5)"; the robot reaches (0.4509, -0.4509): 0.95 away from the
    printed point and 0.07 from its mirror image (0.5, -0.5)."""
    e = bmap.endpoints[0]
    assert not bmap.paper_point_reached
    assert e.distance_to_paper_point > 0.9
    assert e.distance_to_mirror_point < 0.1


def test_start_beyond_sensing_range_stays_put():
    start = np.array([[1.69, -1.69]])   # > s_d = 2 from all three neighbours
    assert all(math.dist(start[0], q) > FIG5.sensing_distance for q in fig3.NEIGHBOURS)
    P, res, _, ns0 = fig3.settle(start, FIG5)
    assert ns0[0] == 0 and res[0] == 0.0
    np.testing.assert_array_equal(P, start)
