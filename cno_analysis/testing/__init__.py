"""Assertions for users' own pytest suites: the toolkit's analyses against the simulator.

- :func:`assert_spacing_matches_simulation` (issue 4): the simulated formation settles at the
  equilibrium spacing of (eq. 10) that the analysis predicts.
- :func:`assert_tracking_bound_holds` (issue 5): the simulated tracking error stays within the
  certified ultimate bound d of (eq. 5).

Both raise :class:`AssertionError` with both sets of numbers when they disagree, and refuse
(``ValueError`` or an AssertionError naming the failed solve) rather than pass when the analysis
could not certify anything.
"""

from .bounds import TRACKING_BOUND_RTOL, assert_tracking_bound_holds, certified_tracking_bound
from .spacing import (SpacingComparison, assert_spacing_matches_simulation,
                      compare_spacing_with_simulation)

__all__ = ["assert_spacing_matches_simulation", "compare_spacing_with_simulation",
           "SpacingComparison", "assert_tracking_bound_holds", "certified_tracking_bound",
           "TRACKING_BOUND_RTOL"]
