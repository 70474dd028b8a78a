"""The repair loop: solve the NLP, verify with the real ``check``, tighten margins, solve again.

1. ``check`` the original set (pass: nothing to repair).
2. Refuse at once what no free field can change: a failing H-stability rule whose four potential
   fields are all fixed, a literal random start (``scenario.redraw_overlaps = false``) that
   already has two robots closer than 2 robot_radius with neither ``scenario.initial_region``
   nor ``formation.robot_radius`` free, a tracking bound
   above ``max_d`` with neither gain free.
3. Each round: the NLP without the formation (the closed-form conditions) gives the nearest
   point of the analytic region; the formation equilibrium is carried there by continuation
   (local minima of Phi along the log-linear path); the full NLP then starts from it and from
   the original point (multi-start). The solution is verified by the scenario run alone (cheap),
   then by the whole ``check``; a failed non-smooth check raises the margin that addresses it
   (transient collisions and other resting formations: the spacing margins; pairs at the
   cut-off: the band margin; a step beyond its RK4 limit: the formation-step constraint).
4. The verdict is ``check``'s: ``found`` only when the whole ``check`` of the candidate says
   ``pass``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..check import PROVIDERS, CheckResult, run_check
from ..errors import ParameterError
from ..jsonio import json_safe
from ..params import Params, to_dict
from ..progress import Progress, checked
from ..status import FAIL, PASS
from . import nlp
from .fields import (SCALE_FIELDS, check_weights, field_value, log_distance, resolve_free,
                     with_values)

__all__ = ["RepairResult", "repair", "initial_min_distance", "MAX_ROUNDS"]

#: Verification rounds before giving up (each costs one NLP and at least one scenario run).
MAX_ROUNDS = 6
#: Continuation steps from the original parameters to the analytic solution.
CONTINUATION_STEPS = 5
#: Positions of check's formation may move by this fraction of r* in the NLP (its branch).
TRUST_RADIUS = 0.25
#: A tightened spacing margin overshoots the measured shortfall by this factor.
TIGHTEN_OVERSHOOT = 1.05


@dataclass
class RepairResult:
    """What ``repair`` found.

    Attributes
    ----------
    found : bool
        The whole ``check`` of ``params`` says ``pass``.
    params : Params
        The repaired set (the closest candidate when not found; the original when nothing
        could be tried).
    distance : float
        sum_f w_f ln(new_f / old_f)^2 over the free fields.
    changes : dict
        ``{"potential.c_r": [old, new], ...}`` for every field that moved.
    check : CheckResult
        ``check`` of ``params``.
    reason : str
        Why nothing passes (empty when found).
    free : list of str
    rounds : list of dict
        One record per round: margins, NLP status, verification outcome.
    check_calls : int
        Whole ``check`` runs; ``scenario_runs`` the cheaper scenario-only screens.
    """

    found: bool
    params: Params
    distance: float
    changes: dict
    check: CheckResult
    reason: str
    free: list
    rounds: list = field(default_factory=list)
    check_calls: int = 0
    scenario_runs: int = 0
    seconds: float = 0.0

    def to_dict(self) -> dict:
        """The ``repair --json`` object (docs/interface.md s. 8) plus evidence keys."""
        return json_safe({"schema": "cno-analysis/repair/1", "found": self.found,
                          "distance": self.distance, "changes": self.changes,
                          "params": to_dict(self.params), "check": self.check.to_dict(),
                          "reason": self.reason or None, "free": list(self.free),
                          "rounds": self.rounds, "check_calls": self.check_calls,
                          "scenario_runs": self.scenario_runs, "seconds": self.seconds})


def initial_min_distance(params: Params) -> float | None:
    """Smallest pair distance of the scenario's start (the run's first sample), or ``None``
    for one robot. The random start is drawn as the simulator draws it
    (cno_analysis/simulate/loop.py: the first of two seeds spawned from ``scenario.seed``)."""
    from scipy.spatial.distance import pdist

    from ..simulate.initial import initial_state

    if params.formation.n_robots < 2:
        return None
    seeds = np.random.SeedSequence(params.scenario.seed).spawn(2)
    q = initial_state(params, np.random.default_rng(seeds[0]))
    return float(np.min(pdist(q[:, :2])))


_CHECK_CACHE: dict = {}
#: Parameter sets whose ``check`` is kept for the process (``check`` is deterministic: seeded
#: runs and starts), so repeated repairs of one set (tests, ``report``) do not repeat it.
CHECK_CACHE_SIZE = 8


def _cached_check(params: Params) -> CheckResult:
    hit = _CHECK_CACHE.get(params)
    if hit is None:
        hit = run_check(params)
        if len(_CHECK_CACHE) >= CHECK_CACHE_SIZE:
            _CHECK_CACHE.pop(next(iter(_CHECK_CACHE)))
        _CHECK_CACHE[params] = hit
    return hit


def _changes(original: Params, new: Params, free: list[str]) -> dict:
    out = {}
    for f in free:
        if f == "scenario.initial_region":
            a, b = list(original.scenario.initial_region), list(new.scenario.initial_region)
        else:
            a, b = field_value(original, f), field_value(new, f)
        if a != b:
            out[f] = [a, b]
    return out


def _failing(result: CheckResult) -> list:
    return [c for c in result.checks if c.status != PASS]


def _scenario_provider():
    return [p for p in PROVIDERS if p[0] == "scenario"]


def _hex(n: int, spacing: float) -> np.ndarray:
    m = int(math.ceil(math.sqrt(n))) + 3
    a, b = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    pts = np.column_stack([(a + 0.5 * b).ravel(), (b * math.sqrt(3) / 2).ravel()]) * spacing
    order = np.argsort(np.einsum("ij,ij->i", pts, pts), kind="stable")
    return pts[order[:n]]


def _start_positions(params: Params, check0: dict) -> np.ndarray | None:
    n = params.formation.n_robots
    if not 2 <= n <= nlp.MAX_NLP_ROBOTS:
        return None
    pos = (check0.get("formation") or {}).get("positions")
    if pos is not None and np.asarray(pos).shape == (n, 2):
        return np.asarray(pos, dtype=float)
    s = math.sqrt(params.potential.l_r)
    rng = np.random.default_rng(params.scenario.seed)
    return (np.asarray(params.reference.position) + _hex(n, s)
            + 0.01 * s * rng.standard_normal((n, 2)))


def _continue_formation(params: Params, free, values: dict, P: np.ndarray) -> np.ndarray:
    """Carry the resting formation from ``params`` to ``values`` along ln-linear steps."""
    z0 = np.array([math.log(field_value(params, f)) for f in free])
    z1 = np.array([math.log(values[f]) for f in free])
    for s in np.linspace(0.0, 1.0, CONTINUATION_STEPS + 1)[1:]:
        step = {f: float(math.exp(a + s * (b - a))) for f, a, b in zip(free, z0, z1)
                if f not in SCALE_FIELDS}
        try:
            P, _ = nlp.relax_formation(with_values(params, step), P)
        except ParameterError:   # an intermediate point outside the rules: skip it
            continue
    return P


def _scalability_status(check: dict) -> str | None:
    """The status of check's ``scalability.h_stability`` (None when it did not run)."""
    return next((c.get("status") for c in check.get("checks") or []
                 if c.get("name") == "scalability.h_stability"), None)


def _pre_checks(params: Params, free: list[str], check0: dict, d0: float | None,
                max_d: float | None, d_now: float | None) -> list[str]:
    """Reasons no free field can repair the set, found without solving."""
    reasons = []
    pot_free = [f for f in free if f.startswith("potential.") and f != "potential.sensing_distance"]
    if not pot_free and _scalability_status(check0) == FAIL:
        reasons.append("scalability.h_stability: the potential the controller descends is "
                       "catastrophic and none of potential.c_a, l_a, c_r, l_r is free")
    need = 2 * params.formation.robot_radius
    if d0 is not None and d0 < need and not ({"scenario.initial_region",
                                              "formation.robot_radius"} & set(free)):
        reasons.append(f"scenario.collisions: the scenario's random start already has two robots "
                       f"{d0:.4g} apart (< 2 robot_radius = {need:g}) at t = 0, which no "
                       f"controller parameter changes; free scenario.initial_region (spread the "
                       f"start) or formation.robot_radius")
    if (max_d is not None and d_now is not None and d_now > max_d
            and not ({"tracking.gamma", "reference.max_speed"} & set(free))):
        reasons.append(f"tracking: d = {d_now:.4g} > --max-d = {max_d:g} and neither "
                       f"tracking.gamma nor reference.max_speed is free")
    return reasons


def _explain(sol: nlp.NlpSolution, params: Params) -> str:
    parts = []
    text = {"order": "l_a > l_r (a stable pair spacing)",
            "h_stability": "the H-stability rule c_r l_r >= c_a l_a",
            "pair": "a sensed pair spacing r* < s_d",
            "equilibrium": "a resting formation of (eq. 10)",
            "spacing": f"equilibrium spacing >= 2 robot_radius = "
                       f"{2 * params.formation.robot_radius:g}",
            "cutoff": "no pair at the sensing cut-off",
            "tracking": "the tracking bound d <= --max-d",
            "heading_step": "k dt within RK4's limit",
            "formation_step": "gamma alpha1 lambda_max dt within RK4's limit",
            "initial_spacing": "a start with every pair >= 2 robot_radius"}
    for g, v in sol.violations.items():
        parts.append(f"{text.get(g, g)} (violated by {v:.3g})")
    extra = (f"; the closest point's equilibrium spacing is {sol.spacing:.4g}"
             if sol.spacing is not None and "spacing" in sol.violations else "")
    return ("no values of the free fields satisfy " + "; ".join(parts) + extra
            + f" (IPOPT: {sol.status})")


def _tighten(margins: nlp.Margins, result: CheckResult, params: Params):
    """Raise the margins that address the failed checks; ``None`` when none can."""
    data = result.to_dict()
    need = 2 * params.formation.robot_radius
    changes = {}
    for c in _failing(result):
        if c.name == "scenario.collisions":
            sc = data.get("scenario") or {}
            step = sc.get("step_stability") or {}
            if c.status == FAIL and sc.get("min_distance"):
                factor = need / max(sc["min_distance"], 1e-12) * TIGHTEN_OVERSHOOT
                changes["spacing"] = (1 + margins.spacing) * factor - 1
                changes["initial_spacing"] = (1 + margins.initial_spacing) * factor - 1
            elif step and not step.get("within_limits", True):
                changes["formation_step"] = True
                changes["step"] = margins.step + 0.05
            else:
                return None
        elif c.name == "formation.safe_separation":
            worst = (data.get("formation") or {}).get("worst_found_min_spacing") or \
                (data.get("formation") or {}).get("min_spacing")
            if not worst:
                return None
            factor = need / worst * TIGHTEN_OVERSHOOT
            changes["spacing"] = max(changes.get("spacing", 0.0),
                                     (1 + margins.spacing) * factor - 1)
        elif c.name == "formation.closed_loop":
            if not (data.get("formation") or {}).get("n_cutoff_pairs"):
                return None   # not the cut-off band: no margin of the NLP addresses it
            changes["cutoff"] = margins.cutoff + 0.05
        elif c.name in ("pair.sensed",):
            changes["sensed"] = margins.sensed + 0.05
        elif c.name == "scalability.h_stability":
            changes["h_stability"] = max(margins.h_stability * 10, 1e-3)
            changes["require_h_stability"] = True
        elif c.name == "formation.equilibrium":
            changes["spacing"] = max(changes.get("spacing", margins.spacing),
                                     margins.spacing + 0.05)
        else:
            return None
    return replace(margins, **changes) if changes else None


def repair(params: Params, free: str | Sequence[str] | None = None,
           fix: str | Sequence[str] | None = None, *, max_d: float | None = None,
           weights: Mapping[str, float] | None = None, max_rounds: int = MAX_ROUNDS,
           progress: Progress | None = None,
           original_check: CheckResult | None = None,
           time_budget_s: float | None = None) -> RepairResult:
    """The parameter set nearest ``params`` that passes ``check``, changing only ``free``.

    Parameters
    ----------
    params : Params
    free, fix : str or list of str, optional
        Dotted fields (comma-separated string or list). Default free fields:
        :data:`~cno_analysis.repair.fields.DEFAULT_FREE` (the potential, alpha1, k, gamma).
    max_d : float, optional
        Required certified tracking bound d of (eq. 5) (``tracking.d``), > 0.
    weights : dict, optional
        Weight of each free field in the distance (default 1).
    max_rounds : int
        Solve / verify / tighten rounds at most.
    progress : callable, optional
        Called with one line per stage; ``None`` is silent.
    original_check : CheckResult, optional
        ``check`` of ``params`` when the caller has it already (``report``).
    time_budget_s : float, optional
        No new round starts after this many seconds (``found`` is then False and ``reason``
        says the budget ran out).

    Returns
    -------
    RepairResult
        ``found`` only when the real ``check`` of the returned set says ``pass``.

    Raises
    ------
    ParameterError
        Bad ``free``/``fix``/``weights``/``max_d`` (naming the option, the value and the rule),
        or ``params`` not a whole :class:`~cno_analysis.params.Params`.
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    Not run here: a repair runs ``check`` several times (``tests/test_repair.py``).

    >>> from cno_analysis.params import DEFAULT
    >>> r = repair(DEFAULT, free="potential.c_r,potential.l_r")     # doctest: +SKIP
    >>> r.found, sorted(r.changes)                                  # doctest: +SKIP
    (True, ['potential.c_r', 'potential.l_r'])
    """
    t_start = time.perf_counter()
    say = checked(progress) or (lambda line: None)
    if not isinstance(params, Params):
        raise ParameterError("params", type(params).__name__, "must be a Params")
    free_list = resolve_free(params, free, fix)
    w = check_weights(weights, free_list)
    run = _Run(params, free_list, w, _checked_max_d(max_d), say, t_start)
    say("checking the original set ...")
    check0 = original_check if original_check is not None else run.full_check(params)
    if run.accepted(check0):
        return run.result(True, params, check0, "", [])
    c0 = check0.to_dict()
    refused, d_unit, d0 = _refuse_at_once(run, check0, c0)
    if refused is not None:
        return refused
    st = _Rounds(margins=nlp.Margins(require_h_stability=_scalability_status(c0) != PASS),
                 best=(params, check0), P0=_start_positions(params, c0),
                 r0=(c0.get("pair") or {}).get("spacing") or math.sqrt(params.potential.l_r),
                 base_values={f: field_value(params, f) for f in free_list},
                 kw=dict(max_d=run.max_d if d_unit else None, d_unit=d_unit,
                         initial_distance=d0))
    return _run_rounds(run, st, max_rounds, time_budget_s, d_unit)


def _checked_max_d(max_d: float | None) -> float | None:
    """``--max-d`` as a float, refused unless finite and > 0."""
    if max_d is not None:
        if isinstance(max_d, bool) or not isinstance(max_d, (int, float)) or not (
                math.isfinite(max_d) and max_d > 0):
            raise ParameterError("--max-d", max_d, "must be a finite number > 0")
        max_d = float(max_d)
    return max_d


def _tracking_d(chk: CheckResult) -> float | None:
    return (chk.sections.get("tracking") or {}).get("d")


@dataclass
class _Run:
    """One repair: the original set, its free fields and weights, and the work counters."""

    params: Params
    free: list
    weights: dict
    max_d: float | None
    say: Callable[[str], None]
    t_start: float
    calls: dict = field(default_factory=lambda: {"check": 0, "scenario": 0})

    def full_check(self, p: Params) -> CheckResult:
        self.calls["check"] += 1
        return _cached_check(p)

    def result(self, found, p, chk, reason, rounds) -> RepairResult:
        return RepairResult(found, p, log_distance(self.params, p, self.weights),
                            _changes(self.params, p, self.free), chk, reason, self.free, rounds,
                            self.calls["check"], self.calls["scenario"],
                            time.perf_counter() - self.t_start)

    def accepted(self, chk: CheckResult) -> bool:
        """check says pass and, with --max-d, its certified d meets the bound."""
        if chk.verdict != PASS:
            return False
        d = _tracking_d(chk)
        return self.max_d is None or (d is not None and d <= self.max_d)


@dataclass
class _Rounds:
    """What the rounds carry: the margins, the best and last candidates, the previous NLP
    solution and the resting formation check found for the last candidate (``hint``)."""

    margins: nlp.Margins
    best: tuple
    P0: np.ndarray | None
    r0: float
    base_values: dict
    kw: dict
    last: Params | None = None
    previous: nlp.NlpSolution | None = None
    hint: np.ndarray | None = None
    rounds: list = field(default_factory=list)


def _refuse_at_once(run: _Run, check0: CheckResult, c0: dict):
    """``(result, d_unit, d0)``: a result when no free field can repair the set, else ``None``
    with d of (eq. 5) per unit reference speed and the start's smallest pair distance."""
    params, max_d = run.params, run.max_d
    d_unit = d_now = None
    W = params.reference.max_speed
    if max_d is not None:
        from ..tracking.analysis import certified_bound

        bound = certified_bound(params.tracking, W)
        if bound.status != PASS:
            return run.result(False, params, check0, "tracking: no certified bound d for the "
                              f"original gains ({bound.message}), so --max-d cannot be "
                              "enforced", []), None, None
        d_now = bound.d
        d_unit = bound.d / W if W > 0 else None
    # a random start with redraw_overlaps is separated by construction, whatever the region
    d0 = (initial_min_distance(params)
          if params.scenario.initial_state is None and not params.scenario.redraw_overlaps
          else None)
    reasons = _pre_checks(params, run.free, c0, d0, max_d, d_now)
    if reasons:
        return run.result(False, params, check0, "; ".join(reasons), []), None, None
    return None, d_unit, d0


def _run_rounds(run: _Run, st: _Rounds, max_rounds: int, time_budget_s: float | None,
                d_unit: float | None) -> RepairResult:
    """Solve, verify and tighten until ``check`` passes, the rounds or the time run out."""
    params = run.params
    for round_no in range(max_rounds):
        if time_budget_s is not None and time.perf_counter() - run.t_start > time_budget_s:
            if st.best[0] is params and st.last is not None:
                st.best = (st.last, run.full_check(st.last))
            return run.result(False, st.best[0], st.best[1], f"time budget of {time_budget_s:g} "
                              f"s spent after {round_no} round(s); failing: "
                              + ", ".join(c.name for c in _failing(st.best[1])), st.rounds)
        run.say(f"round {round_no + 1}: solving the repair NLP (margins "
                f"{st.margins.to_dict()}) ...")
        sol = _solve_round(run, st, round_no)
        if isinstance(sol, RepairResult):
            return sol
        record = st.rounds[-1]
        try:
            candidate = with_values(params, sol.values)
        except ParameterError as exc:
            return run.result(False, st.best[0], st.best[1],
                              f"the NLP's point breaks a rule: {exc}", st.rounds)
        st.last = candidate
        if d_unit is not None and _tracking_tightened(run, st, candidate, record):
            continue
        done = _verify(run, st, candidate, sol, record)
        if done is not None:
            return done
    if st.best[0] is params and st.last is not None:
        st.best = (st.last, run.full_check(st.last))
    return run.result(False, st.best[0], st.best[1], f"no passing set within {max_rounds} "
                      "rounds; failing: " + ", ".join(c.name for c in _failing(st.best[1])),
                      st.rounds)


def _solve_round(run: _Run, st: _Rounds, round_no: int):
    """The round's NLP solution: the analytic NLP, then (when the formation carried there
    breaks a constraint) the full NLP multi-start; a result when either is infeasible."""
    params = run.params
    analytic = nlp.solve_nlp(params, run.free, run.weights, st.margins,
                             [nlp.Start({**st.base_values, "__r": st.r0}, None, "original")],
                             with_formation=False, **st.kw)
    record = {"round": round_no + 1, "margins": st.margins.to_dict(),
              "analytic": {"status": analytic.status, "feasible": analytic.feasible,
                           "violations": analytic.violations}}
    st.rounds.append(record)
    if not analytic.feasible:
        return run.result(False, st.best[0], st.best[1], _explain(analytic, params), st.rounds)
    if st.P0 is None:
        return analytic
    P1, open_groups = _formation_at(run, st, analytic)
    record["formation_at_analytic"] = open_groups
    if not open_groups:
        return analytic
    sol = nlp.solve_nlp(params, run.free, run.weights, st.margins, _starts(st, analytic, P1),
                        **st.kw)
    record["nlp"] = {"status": sol.status, "feasible": sol.feasible,
                     "objective": sol.objective, "violations": sol.violations,
                     "starts": sol.starts}
    if not sol.feasible:
        return run.result(False, st.best[0], st.best[1], _explain(sol, params), st.rounds)
    st.previous = sol
    return sol


def _formation_at(run: _Run, st: _Rounds, analytic: nlp.NlpSolution):
    """The resting formation at the analytic point and the constraint groups it breaks."""
    params = run.params
    if st.hint is not None:
        # the resting formation check found for the last candidate: constrain that one
        try:
            P1, _ = nlp.relax_formation(with_values(params, analytic.values), st.hint)
        except ParameterError:
            P1 = _continue_formation(params, run.free, analytic.values, st.P0)
    else:
        P1 = _continue_formation(params, run.free, analytic.values, st.P0)
    try:
        at_analytic = with_values(params, analytic.values)
        open_groups = nlp.formation_violations(at_analytic, P1, st.margins)
    except ParameterError:
        open_groups = {"rules": True}
    return P1, open_groups


def _starts(st: _Rounds, analytic: nlp.NlpSolution, P1: np.ndarray) -> list:
    """The full NLP's starts."""
    if st.hint is not None:
        # only the formation check settles in, kept on its branch (the NLP could
        # otherwise satisfy the constraints on another resting formation)
        return [nlp.Start({**analytic.values, "__r": analytic.pair_spacing}, P1,
                          "analytic + check's formation", trust=TRUST_RADIUS
                          * (analytic.pair_spacing or st.r0))]
    previous = st.previous
    return [nlp.Start({**analytic.values, "__r": analytic.pair_spacing}, P1,
                      "analytic + continued formation"),
            (nlp.Start({**st.base_values, "__r": st.r0}, st.P0, "original")
             if previous is None else
             nlp.Start({**previous.values, "__r": previous.pair_spacing},
                       previous.positions, "previous round's solution"))]


def _tracking_tightened(run: _Run, st: _Rounds, candidate: Params, record: dict) -> bool:
    """Tighten the tracking margin when the certified bound at the new gains (a proof, cheap
    after the first call) exceeds --max-d."""
    from ..tracking.analysis import certified_bound

    bound = certified_bound(candidate.tracking, candidate.reference.max_speed)
    record["tracking_d"] = bound.d
    if bound.status == PASS and bound.d > run.max_d:
        keep = (1 - st.margins.tracking) * run.max_d / bound.d * 0.99
        st.margins = replace(st.margins, tracking=1 - keep)
        return True
    return False


def _verify(run: _Run, st: _Rounds, candidate: Params, sol: nlp.NlpSolution,
            record: dict) -> RepairResult | None:
    """The scenario screen, then the whole ``check``; a result, or ``None`` with the margins
    tightened for another round."""
    run.say("verifying: the scenario run ...")
    run.calls["scenario"] += 1
    screen = run_check(candidate, providers=_scenario_provider())
    record["scenario"] = screen.verdict
    record["candidate"] = dict(sol.values)
    if screen.verdict != PASS:
        tightened = _tighten(st.margins, screen, run.params)
        if tightened is None:
            st.best = (candidate, run.full_check(candidate))
            return run.result(False, *st.best, "scenario.collisions: " + "; ".join(
                c.detail for c in _failing(screen)), st.rounds)
        st.margins = tightened
        return None
    run.say("verifying: the whole check ...")
    chk = run.full_check(candidate)
    record["check"] = chk.verdict
    record["failing"] = [c.name for c in _failing(chk)]
    st.best = (candidate, chk)
    if run.accepted(chk):
        return run.result(True, candidate, chk, "", st.rounds)
    if chk.verdict == PASS:   # passes, but its certified d is above --max-d
        d = _tracking_d(chk)
        if d is None:
            return run.result(False, candidate, chk, "tracking.d is not certified", st.rounds)
        st.margins = replace(st.margins,
                             tracking=1 - (1 - st.margins.tracking) * run.max_d / d * 0.99)
        return None
    pos = (chk.to_dict().get("formation") or {}).get("positions")
    if pos is not None and st.P0 is not None and np.asarray(pos).shape == st.P0.shape:
        st.hint = np.asarray(pos, dtype=float)
    tightened = _tighten(st.margins, chk, run.params)
    if tightened is None:
        return run.result(False, candidate, chk, "checks that no margin addresses still fail: "
                          + ", ".join(c.name for c in _failing(chk)), st.rounds)
    st.margins = tightened
    return None
