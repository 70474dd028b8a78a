"""The golden-section search shared by the rate and alpha searches of the certificate builders."""

from __future__ import annotations

import math

__all__ = ["golden_section"]


def golden_section(f, lo: float, hi: float, steps: int) -> None:
    """Golden-section search of ``f`` on [lo, hi]: two interior points, then ``steps`` shrinks
    of the bracket, each evaluating ``f`` once (the callers memoise ``f`` and pick the best
    point they saw, so nothing is returned).

    Examples
    --------
    >>> seen = {}
    >>> golden_section(lambda x: seen.setdefault(x, (x - 1.0) ** 2), 0.0, 3.0, 20)
    >>> round(min(seen, key=seen.get), 3)
    1.0
    """
    g = (math.sqrt(5) - 1) / 2
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(steps):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = f(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = f(x2)
