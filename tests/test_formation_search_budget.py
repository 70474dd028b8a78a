"""The adaptive formation search stops on a count, not a clock: the same starts and the same
minima on a fast and on a slow machine (a slower machine is simulated by a CPU clock that runs
faster than the real one)."""

from __future__ import annotations

import math
import time

import pytest

from cno_analysis.formation import budget as budget_mod
from cno_analysis.formation import search
from cno_analysis.formation.budget import Budget
from cno_analysis.params import DEFAULT

POT = DEFAULT.potential
ALPHA1 = DEFAULT.formation.alpha1
N = 20
#: work units: small enough that the test is quick (~0.3 s of solves at N = 20), large enough
#: that the search stops on the count and not on its patience (~8 starts)
CAP = 800.0


def _search(monkeypatch, clock_speed: float, budget_s: float = 4.0):
    real = time.process_time
    t0 = real()
    monkeypatch.setattr(budget_mod.time, "process_time",
                        lambda: t0 + clock_speed * (real() - t0))
    out = search.search_minima(POT, N, ALPHA1, budget=Budget(budget_s, "formation"),
                               max_work=CAP)
    monkeypatch.undo()
    return out


def _summary(out):
    return ([(r["start"], r["status"], r["iterations"]) for r in out.records],
            sorted(round(m.phi_c, 9) for m in out.minima), out.stopped)


def test_a_slower_machine_runs_the_same_starts_and_finds_the_same_minima(monkeypatch):
    # a budget far above the ~0.3 s the count takes here, so that a machine several times
    # slower than this one still stops on the count in both runs
    fast = _search(monkeypatch, 1.0, budget_s=40.0)
    slow = _search(monkeypatch, 2.0, budget_s=40.0)
    assert "units of work done" in fast.stopped
    assert fast.work >= CAP
    assert _summary(slow) == _summary(fast)
    assert slow.work == fast.work


def test_a_much_slower_machine_is_told_the_budget_stopped_the_search(monkeypatch):
    # half of the budget is gone before the count is reached: the stop names the budget
    out = _search(monkeypatch, 40.0)
    assert out.stopped.startswith("half of 4 s (CPU) spent")
    assert out.work < CAP


def test_the_cap_applies_by_default_only_with_a_budget():
    assert search.SEARCH_WORK > CAP
    few = search.search_minima(POT, 3, ALPHA1, max_work=None)
    assert "units of work" not in few.stopped


@pytest.mark.parametrize("n_starts", [3])
def test_a_fixed_number_of_starts_ignores_the_cap(n_starts):
    out = search.search_minima(POT, N, ALPHA1, n_starts=n_starts, max_work=1.0,
                               budget=Budget(10.0, "formation"))
    assert len(out.records) == n_starts


def test_work_counts_evaluations_by_their_pairs_and_is_per_thread():
    import threading

    import numpy as np

    from cno_analysis.formation import phi
    from cno_analysis.formation.budget import work_done, work_ticks

    P = np.random.default_rng(3).uniform(-1, 1, (30, 2))
    mark = work_ticks()
    t = phi.phi_terms(P, POT, ALPHA1)
    assert work_done(since=mark) == round(1000 * (1.0 + t.n_pairs / phi.PAIR_WORK)) / 1000
    seen = []
    th = threading.Thread(target=lambda: seen.append(work_ticks()))
    th.start()
    th.join()
    assert seen == [0]   # another thread's count starts at zero


def test_a_budget_of_work_expires_on_the_count_and_says_so():
    import numpy as np

    from cno_analysis.formation import phi

    b = Budget(math.inf, "start", work=2.5)
    P = np.random.default_rng(4).uniform(-1, 1, (5, 2))
    phi.phi_terms(P, POT, ALPHA1)   # 1 unit and a few pairs
    assert not b.expired()
    phi.phi_terms(P, POT, ALPHA1)
    phi.phi_terms(P, POT, ALPHA1)
    assert b.expired() and b.reason() == "the start work budget of 2.5 units ran out"
    assert not Budget(math.inf, "start").expired()
