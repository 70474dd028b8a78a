"""Exact binomial confidence bounds and the sequential rule of the collision-probability check.

Each simulated start either collides or not: a Bernoulli trial with the unknown collision
probability p of the start distribution. ``proofs/safety.md`` derives what is used here:

- the one-sided Clopper-Pearson bounds (exact: their coverage is at least the confidence for
  every p and every n);
- a group-sequential rule: a few planned looks, the error probability (1 - confidence) split
  evenly over them (Bonferroni), so the decision taken at whichever look stops keeps the
  confidence, whatever the stopping time.
"""

from __future__ import annotations

from dataclasses import dataclass

from scipy.special import betaincinv

__all__ = ["clopper_pearson_upper", "clopper_pearson_lower", "planned_looks", "Decision",
           "sequential_decision", "runs_needed_to_pass", "PASS_DECISION", "FAIL_DECISION",
           "CONTINUE", "UNDECIDED"]

PASS_DECISION = "pass"
FAIL_DECISION = "fail"
CONTINUE = "continue"
UNDECIDED = "undecided"


def _check_counts(k: int, n: int, confidence: float) -> None:
    if not (isinstance(n, int) and n >= 1 and isinstance(k, int) and 0 <= k <= n):
        raise ValueError(f"need integers 0 <= k <= n, n >= 1; got k = {k!r}, n = {n!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")


def clopper_pearson_upper(k: int, n: int, confidence: float) -> float:
    """One-sided exact upper bound on p after ``k`` events in ``n`` trials.

    The p_u with P(Binomial(n, p_u) <= k) = 1 - confidence, i.e. the ``confidence`` quantile
    of Beta(k + 1, n - k); 1 when k = n.

    Examples
    --------
    >>> round(clopper_pearson_upper(0, 29, 0.95), 4)   # the "rule of three": about 3 / n
    0.0981
    """
    _check_counts(k, n, confidence)
    if k == n:
        return 1.0
    return float(betaincinv(k + 1, n - k, confidence))


def clopper_pearson_lower(k: int, n: int, confidence: float) -> float:
    """One-sided exact lower bound on p after ``k`` events in ``n`` trials.

    The p_l with P(Binomial(n, p_l) >= k) = 1 - confidence, the ``1 - confidence`` quantile of
    Beta(k, n - k + 1); 0 when k = 0.

    Examples
    --------
    >>> round(clopper_pearson_lower(8, 8, 0.95), 4)
    0.6877
    """
    _check_counts(k, n, confidence)
    if k == 0:
        return 0.0
    return float(betaincinv(k, n - k + 1, 1.0 - confidence))


def planned_looks(max_runs: int, first: int) -> tuple[int, ...]:
    """The run counts at which the rule looks: ``first``, doubling, and ``max_runs`` last.

    Examples
    --------
    >>> planned_looks(64, 8)
    (8, 16, 32, 64)
    >>> planned_looks(50, 8)
    (8, 16, 32, 50)
    >>> planned_looks(5, 8)
    (5,)
    """
    if max_runs < 1 or first < 1:
        raise ValueError(f"max_runs and first must be >= 1, got {max_runs}, {first}")
    looks, m = [], first
    while m < max_runs:
        looks.append(m)
        m *= 2
    looks.append(max_runs)
    return tuple(looks)


@dataclass(frozen=True)
class Decision:
    """The rule's verdict after ``runs`` trials with ``events`` collisions and ``unknown``
    trials whose outcome was not observed.

    ``upper`` / ``lower`` are the one-sided Clopper-Pearson bounds at the per-look confidence
    ``look_confidence`` = 1 - (1 - confidence) / len(looks).
    """

    outcome: str
    runs: int
    events: int
    unknown: int
    upper: float
    lower: float
    look_confidence: float


def sequential_decision(events: int, runs: int, looks: tuple[int, ...], confidence: float,
                        max_probability: float, unknown: int = 0) -> Decision:
    """Apply the rule at ``runs`` trials (a planned look, or the last run done).

    ``pass`` when the upper bound is <= ``max_probability``, ``fail`` when the lower bound is
    above it, else ``continue`` before the last look and ``undecided`` at it (or when the runs
    stopped short of a look, e.g. on a budget). ``unknown`` trials (outcome not observed) count
    as events for the upper bound and as non-events for the lower one.

    Examples
    --------
    >>> sequential_decision(8, 8, (8, 16, 32, 64), 0.95, 0.1).outcome
    'fail'
    >>> sequential_decision(0, 64, (8, 16, 32, 64), 0.95, 0.1).outcome
    'pass'
    >>> sequential_decision(0, 32, (8, 16, 32, 64), 0.95, 0.1).outcome
    'continue'
    """
    if not 0.0 <= max_probability < 1.0:
        raise ValueError(f"max_probability must be in [0, 1), got {max_probability!r}")
    look_conf = 1.0 - (1.0 - confidence) / len(looks)
    upper = clopper_pearson_upper(events + unknown, runs, look_conf)
    lower = clopper_pearson_lower(events, runs, look_conf)
    if upper <= max_probability:
        outcome = PASS_DECISION
    elif lower > max_probability:
        outcome = FAIL_DECISION
    elif runs in looks[:-1]:
        outcome = CONTINUE
    else:
        outcome = UNDECIDED
    return Decision(outcome, runs, events, unknown, upper, lower, look_conf)


def runs_needed_to_pass(looks: tuple[int, ...], confidence: float,
                        max_probability: float) -> int | None:
    """The first look at which zero collisions would pass (None: not even at the last look).

    Examples
    --------
    >>> runs_needed_to_pass((8, 16, 32, 64), 0.95, 0.1)
    64
    """
    for m in looks:
        if sequential_decision(0, m, looks, confidence, max_probability).outcome == PASS_DECISION:
            return m
    return None

