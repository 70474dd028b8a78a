"""A wall-clock budget shared by the solvers of one analysis (issue 11: ``check`` in seconds).

Every iterative stage asks :meth:`Budget.expired` between iterations and stops with
:meth:`Budget.reason` as its message; the analysis then reports ``inconclusive`` with that
reason instead of running to an iteration limit.

The clock is the process's CPU time (``time.process_time``), not the wall clock: the solvers run
on one thread (``_blas.limited``), so on an idle machine the two agree, and on a shared one (load
average 11 on 2 cores was measured while this was written: wall = 3.5 x CPU) a wall-clock budget
would make the search, and so the verdict, depend on what else runs. The CPU clock keeps a
``check`` reproducible up to timer noise; its wall time is then the CPU time times the load.

The CPU clock still depends on the machine's speed, so the formation search stops on a count of
work instead (:func:`work_done`, ``Budget(work=...)``), and the clock is only the cap behind it.
"""

from __future__ import annotations

import math
import threading
import time

__all__ = ["Budget", "add_work", "work_done", "work_ticks"]

_work = threading.local()
#: Work is counted in integer thousandths of a unit, so that a difference of two counts, and a
#: stop rule on it, do not depend on what was counted before.
_TICKS = 1000


def add_work(units: float) -> None:
    """Count ``units`` of work done on this thread (see :func:`work_done`)."""
    _work.ticks = getattr(_work, "ticks", 0) + round(units * _TICKS)


def work_done(since: int = 0) -> float:
    """Work counted on this thread since the count :func:`work_ticks` returned as ``since``:
    one unit per evaluation of Phi plus one per :data:`~.phi.PAIR_WORK` of its sensed pairs
    (:func:`~.phi.phi_terms`), and each KKT solve of the cut-off by its size
    (:data:`~.cutoff.KKT_SOLVE_WORK`). A count, not a clock: a stop rule on it gives the same
    result on a fast and on a slow machine."""
    return (work_ticks() - since) / _TICKS


def work_ticks() -> int:
    """This thread's count of work, in thousandths of a unit (a mark for :func:`work_done`)."""
    return getattr(_work, "ticks", 0)


class Budget:
    """CPU seconds allowed from construction (``math.inf``: no limit), and optionally units of
    work (:func:`work_done` on the constructing thread): expired when either is used up."""

    def __init__(self, seconds: float = math.inf, what: str = "analysis",
                 work: float = math.inf):
        self.seconds = float(seconds)
        self.what = what
        self.work = float(work)
        self.start = time.process_time()
        self.mark = work_ticks()
        self.cause = ""   # set by share(): the parent budget had run out already

    def elapsed(self) -> float:
        return time.process_time() - self.start

    def remaining(self) -> float:
        return self.seconds - self.elapsed()

    def work_exceeded(self) -> bool:
        return work_done(since=self.mark) > self.work

    def work_left(self) -> float:
        """Units of work still allowed (``math.inf`` without a work limit; may be < 0)."""
        return self.work - work_done(since=self.mark)

    def share(self, parts: int, what: str | None = None) -> Budget:
        """A new budget of one of ``parts`` even parts of what is left: of the CPU seconds
        and of the work (each ``inf`` stays ``inf``), named ``what`` (default: this one's)."""
        parts = max(int(parts), 1)
        part = Budget(max(self.remaining(), 0.0) / parts, self.what if what is None else what,
                      work=max(self.work_left(), 0.0) / parts)
        if self.expired():   # its reason is the parent's, not "a budget of 0 s"
            part.cause = self.reason()
        return part

    def expired(self) -> bool:
        return self.work_exceeded() or self.elapsed() > self.seconds

    def fraction_left(self) -> float:
        return self.remaining() / self.seconds if math.isfinite(self.seconds) else 1.0

    def reason(self) -> str:
        if self.cause:
            return self.cause
        # the clock first: when both ran out, it is the news (a machine slower than the count
        # was sized for, whose results may differ from a faster one's)
        if self.elapsed() > self.seconds or not self.work_exceeded():
            return f"the {self.what} time budget of {self.seconds:g} s (CPU) ran out"
        return f"the {self.what} work budget of {self.work:g} units ran out"

    def __repr__(self) -> str:
        return (f"Budget({self.seconds:g} s, {self.elapsed():.3f} s used; {self.work:g} units, "
                f"{work_done(since=self.mark):g} used)")
