"""The ``scenario`` section of ``check``: collisions over the scenario's start distribution.

- ``scenario.collisions``: the file's own seeded run (its numbers are the section's contract
  keys), then seeded starts ``scenario.seed + i`` simulated until the sequential rule of
  :mod:`cno_analysis.safety.stats` decides (``[safety]``). ``pass`` when the one-sided exact
  upper bound on the collision probability is at most ``safety.max_collision_probability``,
  ``fail`` when the lower bound is above it, ``inconclusive`` otherwise (too few runs, runs the
  simulator could not vouch for, a run larger than :data:`MAX_ROBOT_STEPS`). A fixed start
  (``scenario.initial_state``, no obstacle draws) is decided by its one run.
"""

from __future__ import annotations

from ..safety import stats
from ..safety.collisions import CollisionStudy, RunOutcome, collision_study
from ..scenario.run import ScenarioRun, run_scenario, scenario_steps
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection

__all__ = ["MAX_ROBOT_STEPS", "scenario_data", "study_data", "section"]

#: Largest run ``check`` simulates (robots x steps; about 2 s on this machine).
MAX_ROBOT_STEPS = 1_000_000


def scenario_data(run: ScenarioRun, robot_steps: int) -> dict:
    """The ``scenario`` section's JSON data for a run that was simulated."""
    return {"simulated": True, "status": run.status, "message": run.message,
            "collisions": run.collisions, "obstacle_intrusions": run.obstacle_intrusions,
            "min_distance": run.min_distance, "min_distance_time": run.min_distance_time,
            "min_distance_pair": (None if run.min_distance_pair is None
                                  else list(run.min_distance_pair)),
            "final_min_spacing": run.final_min_spacing,
            "max_tracking_error_final": run.max_tracking_error_final,
            "step_stability": run.step_stability, "warnings": list(run.warnings),
            "robot_steps": robot_steps}


def _own_outcome(params, run: ScenarioRun) -> RunOutcome:
    """The file's own run as the study's first start (simulated once, not twice)."""
    limits = run.step_stability
    within = None if limits is None else bool(limits["within_limits"])
    doubt = (run.message if run.status != "ok" else
             (run.warnings[0] if within is False and run.warnings else ""))
    return RunOutcome(seed=params.scenario.seed, status=run.status, within_step_limits=within,
                      collisions=run.collisions, obstacle_intrusions=run.obstacle_intrusions,
                      min_distance=run.min_distance, min_distance_time=run.min_distance_time,
                      min_distance_pair=run.min_distance_pair, doubt=doubt)


def _fixed_probability(one: RunOutcome) -> float | None:
    """A fixed start's collision probability: 1 or 0 by its one run, None if not vouched for."""
    return 1.0 if one.collided else (0.0 if one.known else None)


def study_data(study: CollisionStudy) -> dict:
    """The ``scenario.safety`` object (docs/interface.md s. 2): the contract's keys first."""
    d, w = study.decision, study.worst
    n = len(study.runs)
    return {
        "runs": n, "runs_with_collision": study.collided_runs,
        "rate": study.collided_runs / n,
        "upper_bound": _fixed_probability(study.runs[0]) if study.fixed else d.upper,
        "confidence": study.confidence,
        "max_collision_probability": study.max_probability,
        "stopped_early": d is not None and n < study.looks[-1],
        "worst": None if w is None else {
            "seed": w.seed,
            "pair": None if w.min_distance_pair is None else list(w.min_distance_pair),
            "time": w.min_distance_time, "distance": w.min_distance},
        "method": ("fixed start: one run decides exactly" if study.fixed else
                   "one-sided Clopper-Pearson at each planned look, the error probability "
                   "split evenly over the looks (Bonferroni)"),
        "decision": None if d is None else d.outcome,
        "lower_bound": None if d is None else d.lower,
        "look_confidence": None if d is None else d.look_confidence,
        "looks": list(study.looks), "runs_not_vouched_for": study.unknown_runs,
        "fixed_start": study.fixed, "stopped": study.stopped,
        "seeds": [study.runs[0].seed, study.runs[-1].seed],
    }


def _worst_text(study: CollisionStudy, need: float) -> str:
    w = study.worst
    if w is None:
        return "no pair distance recorded"
    pair = ("" if w.min_distance_pair is None
            else f" robots {w.min_distance_pair[0]} and {w.min_distance_pair[1]}")
    return (f"closest run: seed {w.seed},{pair} {w.min_distance:.4g} apart at t = "
            f"{w.min_distance_time:g} s (2 robot_radius = {need:g}; replay it with "
            f"scenario.seed = {w.seed} and `cno-analysis simulate`)")


def _collisions_check(params, study: CollisionStudy) -> Check:
    """``scenario.collisions`` from the study's decision (or the fixed start's one run)."""
    need = 2.0 * params.formation.robot_radius
    worst = _worst_text(study, need)
    if study.fixed:
        one = study.runs[0]
        what = (f"fixed start (scenario.initial_state): every run is seed {one.seed}'s; "
                f"{one.collisions} colliding pair(s), {one.obstacle_intrusions} obstacle "
                f"intrusion sample(s); {worst}")
        if one.collided:
            return Check("scenario.collisions", FAIL, f"{what}; collision probability 1")
        if not one.known:
            return Check("scenario.collisions", INCONCLUSIVE,
                         f"{what}; the run is not vouched for: {one.doubt}")
        return Check("scenario.collisions", PASS, f"{what}; collision probability 0")
    d = study.decision
    n = len(study.runs)
    doubts = next((r.doubt for r in study.runs if not r.known and not r.collided), "")
    unknown = f" ({doubts})" if doubts else ""
    what = (f"{n} seeded starts (seeds {study.runs[0].seed}-{study.runs[-1].seed}): "
            f"{study.collided_runs} collided, {study.unknown_runs} not vouched for{unknown}; exact "
            f"one-sided upper bound on the collision probability {d.upper:.4g} at "
            f"{study.confidence:g} confidence ({d.look_confidence:.4g} at each of "
            f"{len(study.looks)} planned looks) against safety.max_collision_probability = "
            f"{study.max_probability:g}; {worst}")
    if d.outcome == stats.PASS_DECISION:
        return Check("scenario.collisions", PASS, what)
    if d.outcome == stats.FAIL_DECISION:
        return Check("scenario.collisions", FAIL,
                     f"{what}; lower bound {d.lower:.4g} > {study.max_probability:g}")
    reachable = stats.runs_needed_to_pass(study.looks, study.confidence, study.max_probability)
    hint = ("" if reachable is not None else
            f"; with these settings even 0 collisions in {study.looks[-1]} runs cannot pass")
    return Check("scenario.collisions", INCONCLUSIVE,
                 f"{what}; undecided ({study.stopped}){hint}: raise safety.runs, or accept a "
                 f"larger safety.max_collision_probability")


def section(params, workers: int = 1) -> CheckSection:
    """Simulate ``params``' scenario from seeded starts and judge the collision probability
    (``workers`` processes for the runs: no number depends on it)."""
    n = params.formation.n_robots
    steps = scenario_steps(params)
    if n * steps > MAX_ROBOT_STEPS:
        data = {"simulated": False, "collisions": None, "obstacle_intrusions": None,
                "robot_steps": n * steps}
        return CheckSection("scenario", data, [Check(
            "scenario.collisions", INCONCLUSIVE,
            f"{n} robots x {steps} steps = {n * steps:.3g} robot-steps is more than check "
            f"simulates ({MAX_ROBOT_STEPS:.0e}); run `cno-analysis simulate` on this file")])
    run = run_scenario(params)
    own = _own_outcome(params, run)
    study = collision_study(params, first=own, workers=workers)
    data = {**scenario_data(run, n * steps), "safety": study_data(study)}
    return CheckSection("scenario", data, [_collisions_check(params, study)])
