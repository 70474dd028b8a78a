"""A wall-clock budget shared by the solvers of one analysis (issue 11: ``check`` in seconds).

Every iterative stage asks :meth:`Budget.expired` between iterations and stops with
:meth:`Budget.reason` as its message; the analysis then reports ``inconclusive`` with that
reason instead of running to an iteration limit.

The clock is the process's CPU time (``time.process_time``), not the wall clock: the solvers run
on one thread (``_blas.limited``), so on an idle machine the two agree, and on a shared one (load
average 11 on 2 cores was measured while this was written: wall = 3.5 x CPU) a wall-clock budget
would make the search, and so the verdict, depend on what else runs. The CPU clock keeps a
``check`` reproducible up to timer noise; its wall time is then the CPU time times the load.
"""

from __future__ import annotations

import math
import time

__all__ = ["Budget"]


class Budget:
    """CPU seconds allowed from construction (``math.inf``: no limit)."""

    def __init__(self, seconds: float = math.inf, what: str = "analysis"):
        self.seconds = float(seconds)
        self.what = what
        self.start = time.process_time()

    def elapsed(self) -> float:
        return time.process_time() - self.start

    def remaining(self) -> float:
        return self.seconds - self.elapsed()

    def expired(self) -> bool:
        return self.elapsed() > self.seconds

    def fraction_left(self) -> float:
        return self.remaining() / self.seconds if math.isfinite(self.seconds) else 1.0

    def reason(self) -> str:
        return f"the {self.what} time budget of {self.seconds:g} s (CPU) ran out"

    def __repr__(self) -> str:
        return f"Budget({self.seconds:g} s, {self.elapsed():.3f} s used)"
