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


# The scalability curve of ``check`` shares a work budget over its N (and their starts): which
# points converge does not depend on the machine's speed either.
CURVE_POT = DEFAULT.replace(potential={
    "c_a": 0.8708035733229043, "l_a": 0.393891622725297, "c_r": 2.613072246358278,
    "l_r": 0.7464210047642371, "sensing_distance": 1.3515238418190763,
}).potential   # set 83 of benchmarks/bench_check_corpus.py: its N = 30 point is cut short
CURVE_NS = (2, 5, 10, 20, 30)
CURVE_WORK = 800.0   # ~0.4 s here; the N = 30 point needs more than twice its share


def _curve(monkeypatch, clock_speed: float, budget_s: float = 20.0):
    from cno_analysis.formation import scalability
    from cno_analysis.formation.budget import work_done, work_ticks

    real = time.process_time
    t0 = real()
    monkeypatch.setattr(budget_mod.time, "process_time",
                        lambda: t0 + clock_speed * (real() - t0))
    mark = work_ticks()
    # 20 s: far above the ~0.4 s the count takes, so a 2x slower clock still stops on it
    curve = scalability.spacing_curve(CURVE_POT, 0.4911141013713615, CURVE_NS,
                                      budget=Budget(budget_s, "scalability curve",
                                                    work=CURVE_WORK))
    monkeypatch.undo()
    return curve, work_done(since=mark)


def test_the_scalability_curve_is_the_same_on_a_slower_machine(monkeypatch):
    fast, fast_work = _curve(monkeypatch, 1.0)
    slow, slow_work = _curve(monkeypatch, 2.0)
    summary = [(p.n_robots, p.status, p.min_spacing, p.median_nearest_spacing, p.reason)
               for p in fast.points]
    assert summary == [(p.n_robots, p.status, p.min_spacing, p.median_nearest_spacing,
                        p.reason) for p in slow.points]
    assert slow_work == fast_work
    last = fast.points[-1]
    assert last.status != "converged" and "work budget" in last.reason
    assert all(p.status == "converged" for p in fast.points[:-1])


def test_a_much_slower_machine_is_told_the_curve_ran_out_of_time(monkeypatch):
    curve, _ = _curve(monkeypatch, 40.0, budget_s=4.0)
    assert "time budget of" in curve.points[-1].reason


def test_a_budget_shares_what_is_left_of_its_clock_and_its_work():
    import numpy as np

    from cno_analysis.formation import phi

    b = Budget(math.inf, "curve", work=10.0)
    phi.phi_terms(np.random.default_rng(5).uniform(-1, 1, (4, 2)), POT, ALPHA1)   # ~1 unit
    part = b.share(3, "point")
    assert part.what == "point" and part.seconds == math.inf
    assert part.work == pytest.approx(b.work_left() / 3) and b.work_left() < 10.0
    assert Budget(6.0, "x").share(2).work == math.inf
    assert 0.0 < Budget(6.0, "x").share(2).seconds <= 3.0
