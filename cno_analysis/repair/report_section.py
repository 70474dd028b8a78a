"""The "nearest passing set" section of ``report`` for a set that fails (issue 15, item 4).

Runs :func:`~.search.repair` with the default free fields under a time budget, reusing the
report's own ``check``; says so when the set passes already, when ``repair`` finds nothing
(with its reason) or when the budget runs out.
"""

from __future__ import annotations

from ..status import PASS
from .cli_output import format_diff
from .search import repair

__all__ = ["REPORT_BUDGET_S", "nearest_passing_set"]

#: ``report`` gives ``repair`` this long before it stops starting new rounds.
REPORT_BUDGET_S = 30.0


def nearest_passing_set(params, check, budget_s: float = REPORT_BUDGET_S) -> dict:
    """``{"text": [...], "table": [(field, change)], "data": {...}}`` for the report."""
    if check.verdict == PASS:
        return {"text": ["The set passes `check`: nothing to repair."], "table": [],
                "data": {"needed": False}}
    res = repair(params, original_check=check, time_budget_s=budget_s)
    data = {"needed": True, "found": res.found, "distance": res.distance,
            "changes": res.changes, "reason": res.reason or None, "seconds": res.seconds,
            "check_calls": res.check_calls, "time_budget_s": budget_s}
    if res.found:
        text = [f"`cno-analysis repair` (default free fields) found the nearest passing set in "
                f"{res.seconds:.1f} s: distance {res.distance:.4g} (sum of squared "
                f"log-ratios); its `check` says pass.", format_diff(res)]
    else:
        text = [f"`cno-analysis repair` (default free fields, at most {budget_s:g} s) found no "
                f"passing set: {res.reason}. Run `cno-analysis repair` with more free fields "
                f"(e.g. `--free potential,formation.alpha1,scenario.initial_region`)."]
    table = [(name, f"{old} -> {new}") for name, (old, new) in res.changes.items()]
    return {"text": text, "table": table, "data": data}
