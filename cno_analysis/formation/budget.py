"""A wall-clock budget shared by the solvers of one analysis (issue 11: ``check`` in seconds).

Every iterative stage asks :meth:`Budget.expired` between iterations and stops with
:meth:`Budget.reason` as its message; the analysis then reports ``inconclusive`` with that
reason instead of running to an iteration limit.
"""

from __future__ import annotations

import math
import time

__all__ = ["Budget"]


class Budget:
    """Seconds allowed from construction (``math.inf``: no limit)."""

    def __init__(self, seconds: float = math.inf, what: str = "analysis"):
        self.seconds = float(seconds)
        self.what = what
        self.start = time.perf_counter()

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def remaining(self) -> float:
        return self.seconds - self.elapsed()

    def expired(self) -> bool:
        return self.elapsed() > self.seconds

    def fraction_left(self) -> float:
        return self.remaining() / self.seconds if math.isfinite(self.seconds) else 1.0

    def reason(self) -> str:
        return f"the {self.what} time budget of {self.seconds:g} s ran out"

    def __repr__(self) -> str:
        return f"Budget({self.seconds:g} s, {self.elapsed():.3f} s used)"
