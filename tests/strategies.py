"""Hypothesis strategies for valid parameter sets."""

from __future__ import annotations

import math

from hypothesis import strategies as st

from cno_analysis.params import PotentialParams


def _log_uniform(lo, hi):
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


@st.composite
def potentials(draw, sensing=math.inf):
    """Valid potential parameters away from the degenerate l_a = l_r and c_r l_a = c_a l_r.

    |ln(l_a/l_r)| >= 0.05 and |ln(c_r l_a/(c_a l_r))| >= 1e-3 keep the closed form for r* well
    conditioned: its relative rounding error is ~eps/|ln x| (see tests/test_pair.py).
    """
    c_a = draw(_log_uniform(0.1, 10.0))
    c_r = draw(_log_uniform(0.1, 10.0))
    l_a = draw(_log_uniform(0.05, 5.0))
    l_r = draw(_log_uniform(0.05, 5.0))
    if abs(math.log(l_a / l_r)) < 0.05:
        l_r = l_a * 1.5
    ratio = c_r * l_a / (c_a * l_r)
    if abs(math.log(ratio)) < 1e-3:
        c_r *= 1.5
    return PotentialParams(c_a=c_a, l_a=l_a, c_r=c_r, l_r=l_r, sensing_distance=sensing)
