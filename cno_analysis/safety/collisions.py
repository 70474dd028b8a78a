"""Collision probability over the scenario's start distribution (eq. 3, 4, 7-11 simulated).

One run from one seeded start says nothing about the next start: the Fig. 5 set collides in
one run and not in another. This module simulates independent starts, seeds ``scenario.seed``,
``seed + 1``, ..., so that each run replays with ``cno-analysis simulate`` on the file with its
seed, and the draw does not depend on how the runs are spread over workers. Every run is a
Bernoulli trial (a pair closer than 2 robot_radius or a robot inside an obstacle, at any
sample); :mod:`.stats` turns the counts into exact bounds and the sequential decision.

A run that did not complete, or whose ``scenario.dt`` is beyond the RK4 limits of its final
configuration (:mod:`cno_analysis.scenario.step_stability`), is an unknown outcome: it counts as
a collision for the upper bound and as none for the lower one, so neither decision can be
won by a run the simulator could not vouch for.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

from . import stats

__all__ = ["RunOutcome", "CollisionStudy", "fixed_start", "run_start", "collision_study",
           "MAX_STUDY_ROBOT_STEPS", "POOL_MIN_SECONDS"]

#: Most robot-steps (robots x steps x runs) a study simulates (about a minute here); the runs
#: stop there and an undecided study says so.
MAX_STUDY_ROBOT_STEPS = 20_000_000


@dataclass(frozen=True)
class RunOutcome:
    """One simulated start: its seed, the simulator's status and the closest approach."""

    seed: int
    status: str
    within_step_limits: bool | None
    collisions: int
    obstacle_intrusions: int
    min_distance: float | None
    min_distance_time: float | None
    min_distance_pair: tuple[int, int] | None
    #: why the run is not vouched for (the simulator's message or the step-limit warning)
    doubt: str = ""

    @property
    def known(self) -> bool:
        """The run completed with ``scenario.dt`` inside its RK4 limits (or none apply)."""
        return self.status == "ok" and self.within_step_limits is not False

    @property
    def collided(self) -> bool:
        return self.collisions > 0 or self.obstacle_intrusions > 0


@dataclass(frozen=True)
class CollisionStudy:
    """The runs of a study and the sequential decision on them.

    ``fixed`` is True when every start is the same (``scenario.initial_state`` and no obstacle
    draws): one run then decides exactly (the probability is 0 or 1). ``stopped`` says why the
    runs ended: the decision, the last planned run, or the robot-step budget.
    """

    fixed: bool
    runs: tuple[RunOutcome, ...]
    looks: tuple[int, ...]
    decision: stats.Decision | None
    confidence: float
    max_probability: float
    stopped: str

    @property
    def collided_runs(self) -> int:
        return sum(r.collided for r in self.runs)

    @property
    def unknown_runs(self) -> int:
        return sum(not r.known and not r.collided for r in self.runs)

    @property
    def worst(self) -> RunOutcome | None:
        """The run with the smallest pair distance (the first one on a tie)."""
        scored = [r for r in self.runs if r.min_distance is not None]
        return min(scored, key=lambda r: r.min_distance, default=None)


def fixed_start(params) -> bool:
    """Every seed gives the same run: a given initial state and no random obstacle angles."""
    return params.scenario.initial_state is not None and not params.obstacles


def run_start(params, seed: int) -> RunOutcome:
    """Simulate ``params``' scenario from seed ``seed`` and record its outcome."""
    from ..scenario import step_stability
    from ..simulate import simulate

    steps = max(1, round(params.scenario.duration / params.scenario.dt))
    # only the first and last frames are kept: the metrics still see every step
    r = simulate(params.replace(scenario={"seed": seed}), record_every=steps)
    info = step_stability.attach(r) if r.status == "ok" else None
    s = r.summary
    pair = s.get("min_distance_pair")
    doubt = (r.message if r.status != "ok" else
             (r.warnings[0] if info is not None and not info["within_limits"] else ""))
    return RunOutcome(seed=seed, status=r.status,
                      within_step_limits=None if info is None else bool(info["within_limits"]),
                      collisions=int(s["collisions"]),
                      obstacle_intrusions=int(s["obstacle_intrusions"]),
                      min_distance=s["min_distance"], min_distance_time=s.get("min_distance_time"),
                      min_distance_pair=None if pair is None else (int(pair[0]), int(pair[1])),
                      doubt=doubt)


def collision_study(params, progress: Callable[[str], None] | None = None,
                    runner: Callable[[object, int], RunOutcome] | None = None, *,
                    first: RunOutcome | None = None, workers: int = 1) -> CollisionStudy:
    """Simulate seeded starts until the sequential rule decides (``[safety]``).

    Parameters
    ----------
    params : Params
        The whole set; ``[safety]`` gives the runs, the first look, the confidence and the
        largest acceptable collision probability.
    progress : callable, optional
        Called with a line at each planned look.
    runner : callable, optional
        ``runner(params, seed) -> RunOutcome``; default :func:`run_start`, which simulates
        (tests substitute runs of known probability). Only the default runs in processes.
    first : RunOutcome, optional
        The run of seed ``scenario.seed`` when the caller has simulated it already.
    workers : int
        Processes for the runs between two looks (the default runner only). The runs, and so
        every number, are the same for any count: each run depends on its seed alone.

    Returns
    -------
    CollisionStudy
    """
    sf = params.safety
    base = params.scenario.seed
    done: dict[int, RunOutcome] = {} if first is None else {base: first}

    def batch(seeds):
        todo = [s for s in seeds if s not in done]
        done.update(zip(todo, _run_all(params, todo, runner, workers)))
        return [done[s] for s in seeds]

    if fixed_start(params):
        return CollisionStudy(True, tuple(batch([base])), (1,), None, sf.confidence,
                              sf.max_collision_probability, "fixed start: one run decides")
    steps = max(1, round(params.scenario.duration / params.scenario.dt))
    per_run = params.formation.n_robots * steps
    affordable = max(1, MAX_STUDY_ROBOT_STEPS // per_run)
    looks = stats.planned_looks(sf.runs, min(sf.first_look, sf.runs))
    runs: list[RunOutcome] = []
    decision, stopped = None, ""
    for look in looks:
        end = min(look, affordable)
        runs += batch(list(range(base + len(runs), base + end)))
        if end < look:
            stopped = (f"the budget of {MAX_STUDY_ROBOT_STEPS:.0e} robot-steps allows "
                       f"{affordable} run(s) of {per_run} robot-steps")
            break
        decision = _decide(runs, looks, sf)
        if progress is not None:
            progress(f"safety: {len(runs)} runs, {decision.events} collided, upper bound "
                     f"{decision.upper:.3g} ({decision.outcome})")
        if decision.outcome in (stats.PASS_DECISION, stats.FAIL_DECISION):
            stopped = f"decided at the planned look of {len(runs)} runs"
            break
        if all(not r.known and not r.collided for r in runs):
            # no run vouched for: more of the same cannot decide anything (stopping to say
            # "undecided" claims nothing, so it costs no confidence)
            stopped = f"none of the first {len(runs)} runs is vouched for ({runs[0].doubt})"
            break
    if decision is None or decision.runs != len(runs):
        decision = _decide(runs, looks, sf)   # the runs the budget allowed, short of a look
    if decision.outcome == stats.CONTINUE:    # stopped before the last look, undecided
        decision = dataclasses.replace(decision, outcome=stats.UNDECIDED)
    return CollisionStudy(False, tuple(runs), looks, decision, sf.confidence,
                          sf.max_collision_probability,
                          stopped or f"the last planned run ({len(runs)})")


#: Below this much estimated serial time a batch of runs is not worth starting processes.
POOL_MIN_SECONDS = 2.0


def _run_all(params, seeds, runner, workers) -> list[RunOutcome]:
    """The outcomes of ``seeds`` in order: in-process, or over ``workers`` processes."""
    import time

    if not seeds:
        return []
    t0 = time.perf_counter()
    pooled = runner is None
    runner = runner or run_start
    out = [runner(params, seeds[0])]
    rest = seeds[1:]
    estimate = (time.perf_counter() - t0) * len(rest)
    if pooled and workers > 1 and len(rest) > 1 and estimate > POOL_MIN_SECONDS:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the simulator's OpenMP threads do not survive a fork
        with ProcessPoolExecutor(max_workers=min(workers, len(rest)),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            return out + list(pool.map(run_start, [params] * len(rest), rest))
    return out + [runner(params, s) for s in rest]


def _decide(runs, looks, sf) -> stats.Decision:
    collided = sum(r.collided for r in runs)
    unknown = sum(not r.known and not r.collided for r in runs)
    return stats.sequential_decision(collided, len(runs), looks, sf.confidence,
                                     sf.max_collision_probability, unknown=unknown)
