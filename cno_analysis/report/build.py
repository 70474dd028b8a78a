"""``cno-analysis report``: gather every analysis of a parameter set and write the report.

:func:`gather` runs ``check`` and the analyses behind each section and returns a :class:`Report`:
sections of text, tables and figures whose every number comes from a result object of the
toolkit. :func:`build_report` writes it (docs/interface.md s. 4) as ``report.html`` (self-contained,
figures embedded), ``report.md``, ``report.json`` (the check object plus a ``report`` key holding
everything the report shows) and ``figures/*.png``, atomically: into a temporary directory next
to ``out_dir``, then renamed over it.

A section whose analysis is not part of the toolkit yet, or raised, says so
("not available: ...") and shows no numbers.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import math
import os
import shutil
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from .. import params as params_mod
from ..check import CheckResult, run_check
from ..errors import InputError
from ..interrupt import reraise_if_interrupted
from ..jsonio import dumps, json_safe
from ..params import Params, require_params
from ..progress import Progress, checked
from ..status import PASS
from .section import Section

__all__ = ["REPORT_SCHEMA", "PAPER_SCENARIOS", "Section", "Report", "gather", "build_report",
           "write_report"]

REPORT_SCHEMA = "cno-analysis/report/1"

#: The paper's scenarios (examples/ files) run with the report's gains, in this order.
PAPER_SCENARIOS = (
    ("fig4_path", "Fig. 4: reference path P_r = (t, sin t^2)"),
    ("fig4_leader", "Fig. 4: leader following"),
    ("fig5_flocking", "Fig. 5: flocking of 20 robots at (0, 0)"),
    ("fig6_tunnel", "Fig. 6: five robots through a tunnel"),
)

#: Grid of the Theorem 1 region figure: c_r/c_a and l_r/l_a over four decades.
REGION_GRID = np.geomspace(1e-2, 1e2, 81)


@dataclass
class Report:
    """Everything a report shows: the check result, the sections and the rendered figures."""

    params: Any
    source: str | None
    check: CheckResult
    sections: list[Section]
    figures: dict[str, bytes]
    captions: dict[str, str]
    wall_time_s: float = 0.0

    @property
    def title(self) -> str:
        name = Path(self.source).stem if self.source else "default (paper's Fig. 5 set)"
        return f"cno-analysis report: {name}"

    def to_dict(self) -> dict:
        """The check object (docs/interface.md s. 2) plus a ``report`` key with every section."""
        out = self.check.to_dict()
        out["report"] = json_safe({
            "schema": REPORT_SCHEMA,
            "source": self.source,
            "parameters": params_mod.to_dict(self.params),
            "sections": {s.key: s.to_dict() for s in self.sections},
            "figures": {f"figures/{k}.png": self.captions.get(k, "") for k in self.figures},
        })
        return out


def _fmt(x, digits: int = 4) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        if not math.isfinite(x):
            return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
        return f"{x:.{digits}g}"
    return str(x)


def _optional(module: str, *names: str):
    """Import ``names`` from ``module`` or return the reason they are not available."""
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        return None, f"{module} is not part of the toolkit yet ({exc})"
    missing = [n for n in names if not hasattr(mod, n)]
    if missing:
        return None, f"{module} does not provide {', '.join(missing)} yet"
    return tuple(getattr(mod, n) for n in names), ""


class _Context:
    """What the section builders share: the parameters, the check, the figures made so far."""

    def __init__(self, params, check: CheckResult, progress):
        self.params = params
        self.check = check
        self.checks = check.to_dict()
        self.figures: dict[str, bytes] = {}
        self.captions: dict[str, str] = {}
        self.progress = progress
        self.cache: dict[str, Any] = {}

    def figure(self, name: str, fig, caption: str) -> str:
        from . import figures as figs

        self.figures[name] = figs.to_png(fig)
        self.captions[name] = caption
        return name

    def say(self, line: str) -> None:
        if self.progress is not None:
            self.progress(line)


# ----------------------------------------------------------------------------- sections


def _section_verdict(ctx: _Context) -> Section:
    c = ctx.check
    failing = [x for x in c.checks if x.status != PASS]
    s = Section("verdict", "Verdict")
    s.text.append(f"Overall verdict of `cno-analysis check`: {c.verdict.upper()} "
                  f"({len(c.checks)} checks, {len(failing)} not passing).")
    if failing:
        s.text.append("Checks that do not pass:")
        s.table = [(x.name, f"{x.status}: {x.detail}") for x in failing]
    else:
        s.text.append("Every check passes.")
    s.data = {"verdict": c.verdict, "failing": [x.to_dict() for x in failing],
              "n_checks": len(c.checks)}
    return s


def _section_checks(ctx: _Context) -> Section:
    s = Section("checks", "All checks")
    s.table = [(x.name, f"{x.status}: {x.detail}") for x in ctx.check.checks]
    s.data = {"checks": [x.to_dict() for x in ctx.check.checks]}
    return s


def _section_audit(ctx: _Context) -> Section:
    a = ctx.checks.get("audit")
    s = Section("audit", "Equation audit: eq. 6 against eq. 7")
    if a is None:
        s.available, s.reason = False, "the audit section of check is missing"
        return s
    s.text.append(a["explanation"])
    s.table = [("-grad(eq. 6) equals eq. 7", _fmt(a["eq6_matches_eq7"])),
               ("attractive term sign", a["attractive_term_sign"]),
               ("repulsive term sign", a["repulsive_term_sign"]),
               ("max relative error, eq. 6 as printed", _fmt(a["eq6_max_rel_error"])),
               ("max relative error, corrected potential", _fmt(a["corrected_max_rel_error"])),
               ("samples", _fmt(a["n_samples"])),
               ("potential used", a["potential_used"])]
    s.data = a
    return s


def _section_pair(ctx: _Context) -> Section:
    from ..model import numeric as num
    from . import figures as figs

    p = ctx.checks.get("pair")
    pot = ctx.params.potential
    s = Section("pair", "Two robots: equilibrium spacing r* and its stability")
    if p is None:
        s.available, s.reason = False, "the pair section of check is missing"
        return s
    r_star = p.get("spacing")
    s_d = pot.sensing_distance
    r_hi = max(3.0 * (r_star or 0.0), 3.0 * math.sqrt(max(pot.l_a, pot.l_r)))
    if math.isfinite(s_d):
        r_hi = max(r_hi, 1.15 * s_d)
    r = np.linspace(1e-3 * r_hi, r_hi, 400)
    u, du, _ = num.radial(r, pot)
    s.figures.append(ctx.figure(
        "potential_force", figs.potential_and_force(r, u, -du, r_star=r_star, sensing_distance=s_d),
        "Pair energy u(r) = c_r e^(-r^2/l_r) - c_a e^(-r^2/l_a) and radial force -u'(r) "
        "(eq. 7), with the equilibrium spacing r* and the sensing distance s_d."))
    ev = p.get("hessian_eigenvalues")
    s.table = [("equilibrium exists", _fmt(p["exists"])),
               ("r* (CasADi rootfinder)", _fmt(r_star, 10)),
               ("r* (closed form)", _fmt(p.get("closed_form_spacing"), 10)),
               ("relative difference", _fmt(p.get("spacing_rel_error"), 3)),
               ("Hessian eigenvalues (radial, tangential)",
                "n/a" if ev is None else f"{_fmt(ev[0])}, {_fmt(ev[1], 3)}"),
               ("stable", _fmt(p["stable"])),
               ("sensing distance s_d", _fmt(s_d)),
               ("sensed at equilibrium (r* < s_d)", _fmt(p["sensed_at_equilibrium"])),
               ("force jump at s_d", _fmt(p.get("cutoff_force_jump"))),
               ("peak force", _fmt(p.get("max_force")))]
    s.text.append("The tangential Hessian eigenvalue is zero: rotating the pair costs nothing, "
                  "so the distance settles while the bearing is free.")
    s.data = {**p, "curve": {"r": r[::8], "u": u[::8], "force": (-du)[::8]}}
    return s


#: Grid of the H-stability panel (each point is a full h_stability analysis, ~10 ms); an even
#: count keeps l_r = l_a (where the potential degenerates) off the grid.
H_GRID = np.geomspace(1e-2, 1e2, 20)


@functools.cache
def _h_region() -> tuple[np.ndarray, np.ndarray] | tuple[None, str]:
    """H-stability over :data:`H_GRID` from the scalability analysis (cached: it does not
    depend on the parameter set, only on the ratios c_r/c_a and l_r/l_a)."""
    fns, reason = _optional("cno_analysis.formation.scalability", "h_stability")
    if fns is None:
        return None, reason
    (h_stability,) = fns
    base = params_mod.PotentialParams(c_a=1.0, l_a=1.0, sensing_distance=math.inf)
    mask = np.zeros((len(H_GRID), len(H_GRID)), dtype=bool)
    for iy, yy in enumerate(H_GRID):
        for ix, xx in enumerate(H_GRID):
            if yy == 1.0:
                continue
            mask[iy, ix] = h_stability(dataclasses.replace(base, c_r=float(xx),
                                                           l_r=float(yy))).h_stable
    return H_GRID, mask


def _section_theorem1(ctx: _Context) -> Section:
    from .. import pair
    from . import figures as figs

    t = ctx.checks.get("theorem1")
    pot = ctx.params.potential
    s = Section("theorem1", "Theorem 1 and H-stability")
    if t is None:
        s.available, s.reason = False, "the theorem1 section of check is missing"
        return s
    x = y = REGION_GRID
    # Only Theorem 1's printed condition is read here; it depends on the potential alone.
    stub = SimpleNamespace(exists=False, stable=False, sensed_at_equilibrium=False)
    printed = np.zeros((len(y), len(x)), dtype=bool)
    base = dataclasses.replace(pot, c_a=1.0, l_a=1.0, sensing_distance=math.inf)
    for iy, yy in enumerate(y):
        for ix, xx in enumerate(x):
            if yy != 1.0:
                q = dataclasses.replace(base, c_r=float(xx), l_r=float(yy))
                printed[iy, ix] = pair.theorem1(q, stub).printed
    panels = [(x, y, printed, "Theorem 1's condition", "C2")]
    ctx.say("H-stability region")
    hx, h = _h_region()
    if hx is not None:
        panels.append((hx, hx, h, "H-stable (no collapse as N grows)", "C0"))
    point = (pot.c_r / pot.c_a, pot.l_r / pot.l_a)
    s.figures.append(ctx.figure(
        "theorem1_region", figs.theorem1_region(panels, point=point),
        "Theorem 1's condition (left) and H-stability of the pair energy (right: the energy is "
        "bounded below by -B N, so the spacing does not collapse as N grows) in the "
        "(c_r/c_a, l_r/l_a) plane, each cell one parameter set analysed by the toolkit; the star "
        "is this parameter set."))
    s.table = [("c_r/c_a, l_r/l_a", f"{_fmt(point[0])}, {_fmt(point[1])}"),
               ("printed condition", _fmt(t["printed"])),
               ("derived condition (stable pair equilibrium)", _fmt(t["derived"])),
               ("equivalent", t.get("equivalent", "")),
               ("claim holds for an isolated pair (also r* < s_d)",
                _fmt(t.get("claim_holds_for_pair")))]
    sc = ctx.checks.get("scalability")
    if sc is not None:
        s.table.append(("H-stable (scalability analysis)", f"{_fmt(sc.get('h_stable'))}: "
                                                            f"{sc.get('reason', '')}"))
    if hx is None:
        s.text.append(f"H-stability region not available: {h}.")
    s.text.extend(t.get("caveats", []))
    s.data = {**t, "point": point, "h_stable_available": hx is not None}
    return s


def _section_formation(ctx: _Context) -> Section:
    from . import figures as figs

    s = Section("formation", "Formation equilibrium of N robots")
    sec = ctx.checks.get("formation")
    if sec is None:
        s.available, s.reason = False, "the formation section of check is not available"
        return s
    p = ctx.params
    n = sec["n_robots"]
    P = np.asarray(sec.get("positions", []), float).reshape(-1, 2)
    ev, ev_note = None, ""
    fns, reason = _optional("cno_analysis.formation.equilibrium", "hessian_spectrum")
    if fns is not None and len(P) and sec.get("status") == "converged":
        sp = fns[0](P, p.potential, sec["alpha1"], tuple(sec.get("reference", (0.0, 0.0))))
        if sp.eigenvalues is not None:
            ev = np.asarray(sp.eigenvalues, float)
        else:
            ev_note = f"spectrum by {sp.method}: only its extremes are known"
    elif fns is None:
        ev_note = reason
    converged = sec.get("status") == "converged"
    if not converged:
        s.text.append(f"The equilibrium solver did not converge ({sec.get('status')}): the "
                      "positions below are the best point found, not a certified equilibrium.")
    if len(P):
        s.figures.append(ctx.figure(
            "formation_equilibrium",
            figs.equilibrium_formation(P, ev, sensing_distance=p.potential.sensing_distance,
                                       robot_radius=p.formation.robot_radius,
                                       reference=tuple(sec.get("reference", (0.0, 0.0)))),
            f"The {'equilibrium' if converged else 'best point (NOT converged)'} of (eq. 10) "
            f"for N = {n} robots around the fixed reference P_r (grey lines: sensed pairs, "
            "circles: robot radius) and the Hessian spectrum of Phi there (after projecting "
            "the symmetry modes)."))
    spec = sec.get("spectrum") or {}
    s.table = [("status", _fmt(sec.get("status"))),
               ("residual ||grad Phi||_inf (tolerance)",
                f"{_fmt(sec.get('residual'), 3)} ({_fmt(sec.get('residual_tolerance'), 3)})"),
               ("minimum spacing", _fmt(sec.get("min_spacing"))),
               ("mean / median nearest-neighbour spacing",
                f"{_fmt(sec.get('mean_nearest_spacing'))} / "
                f"{_fmt(sec.get('median_nearest_spacing'))}"),
               ("required spacing 2 robot_radius", _fmt(sec.get("required_spacing"))),
               ("safe separation", _fmt(sec.get("safe_separation"))),
               ("stable (strict local minimum)", _fmt(sec.get("stable"))),
               ("Hessian eigenvalues negative / zero / positive",
                f"{spec.get('negative')} / {spec.get('zero')} / {spec.get('positive')} "
                f"(projected {spec.get('projected_symmetry_modes')}, smallest "
                f"{_fmt(spec.get('min_eigenvalue'), 3)})"),
               ("pairs within 5% of s_d", _fmt(sec.get("n_cutoff_pairs"))),
               ("distinct minima seen", _fmt(sec.get("distinct_minima")))]
    cl = sec.get("closed_loop")
    if isinstance(cl, dict):
        unmet = cl.get("local_conditions_unmet") or []
        s.table.append(("coupled loop (formation.closed_loop)",
                        f"{cl.get('method') or 'no certificate'}; tracking bound "
                        f"{_fmt(cl.get('tracking_bound'))}; "
                        f"transverse rate {_fmt(cl.get('transverse_rate'))}; RK4 step limit "
                        f"{_fmt(cl.get('rk4_dt_limit'))}"
                        + (f"; local conditions not met: {'; '.join(map(str, unmet))}"
                           if unmet else "")))
    if ev_note:
        s.text.append(f"Hessian spectrum figure: {ev_note}.")
    s.data = {"check_section": {k: v for k, v in sec.items() if k != "starts"},
              "hessian_eigenvalues": ev}
    return s


def _section_scalability(ctx: _Context) -> Section:
    from . import figures as figs

    s = Section("scalability", "Scalability: spacing against N")
    sec = ctx.checks.get("scalability")
    if sec is None:
        s.available, s.reason = False, "the scalability section of check is not available"
        return s
    series = []
    curve = sec.get("curve")
    if curve:
        series.append(_series(curve, f"with the alpha1 = {_fmt(curve['alpha1'])} pull"))
    fns, reason = _optional("cno_analysis.formation.scalability", "spacing_curve")
    if fns is not None and curve:
        ctx.say("spacing vs N without the alpha1 pull")
        ns = [pt["n_robots"] for pt in curve["points"]]
        free = fns[0](ctx.params.potential, ctx.params.formation.alpha1, ns, pull=False)
        series.append(_series(free.to_dict(), "pure potential (alpha1 -> inf)"))
    if series:
        s.figures.append(ctx.figure(
            "spacing_vs_n",
            figs.spacing_vs_n(series, robot_radius=ctx.params.formation.robot_radius,
                              r_star=ctx.checks.get("pair", {}).get("spacing")),
            "Equilibrium spacing (mean nearest neighbour, minimum) against the number of robots, "
            "with the pull of (eq. 10) toward a fixed reference and without it; each point is a "
            "converged equilibrium (hollow points did not converge)."))
    s.table = [("classification", _fmt(sec.get("verdict"))),
               ("H-stable", _fmt(sec.get("h_stable"))),
               ("why", _fmt(sec.get("reason"))),
               ("integral of u over the plane", _fmt(sec.get("integral_u"))),
               ("with the cut-off s_d, u 1{r < s_d}", f"{_fmt(sec.get('with_cutoff'))}: "
                                                      f"{_fmt(sec.get('with_cutoff_reason'))}"),
               ("the energy the swarm decreases, (u - u(s_d)) 1{r < s_d} (decides the check)",
                f"{_fmt(sec.get('controller'))}: {_fmt(sec.get('controller_reason'))}")]
    for ser in series:
        s.table.append((f"log-log slope of spacing vs N, {ser['label']}", _fmt(ser["exponent"], 3)))
    if sec.get("witness"):
        s.table.append(("collapse witness", str(sec["witness"].get("kind"))))
    s.data = {"check_section": sec, "series": series}
    return s


def _series(curve: dict, label: str) -> dict:
    pts = curve["points"]
    return {"label": label, "exponent": curve.get("exponent"),
            "n": [p["n_robots"] for p in pts],
            "min_spacing": [p["min_spacing"] for p in pts],
            "mean_nearest_spacing": [p["mean_nearest_spacing"] for p in pts],
            "converged": [p["status"] == "converged" for p in pts]}


def _error_paths(run, max_paths: int = 20):
    """(rho, dphi) of each robot over a run, from its recorded states and desired points."""
    P, phi, Pd = run.state[:, :, :2], run.state[:, :, 2], run.desired
    e = Pd - P
    rho = np.hypot(e[..., 0], e[..., 1])
    bearing = np.arctan2(e[..., 1], e[..., 0])
    dphi = np.arctan2(np.sin(bearing - phi), np.cos(bearing - phi))
    step = max(1, rho.shape[1] // max_paths)
    return [np.column_stack([rho[:, i], dphi[:, i]]) for i in range(0, rho.shape[1], step)]


def _section_tracking(ctx: _Context) -> Section:
    from . import figures as figs

    s = Section("tracking", "Tracking loop: ultimate bounds of eq. 5")
    sec = ctx.checks.get("tracking")
    if sec is None:
        s.available = False
        s.reason = "the tracking section of check is not available"
        return s
    an, lmi, cert = sec.get("analytic") or {}, sec.get("lmi") or {}, sec.get("certificate") or {}
    worst = sec.get("simulated_worst") or {}
    ff = sec.get("feedforward") == "exact"
    # Only the interval-proved certificate of this loop is a bound ("pass", drawn in colour);
    # W/gamma holds only while no target passes through the robot, the LMI bounds only the
    # linearisation at rho = 0.
    methods = [
        {"method": f"certificate ({cert.get('kind') or 'none'}, interval proof)",
         "d": cert.get("d"), "delta": cert.get("delta"), "status": cert.get("status") or "n/a"},
        {"method": "analytic W/gamma (no pass-through)",
         "d": an.get("exact_feedforward_d") if ff else None,
         "delta": an.get("exact_feedforward_delta") if ff else None,
         "status": "assumes no pass-through" if ff else "n/a"},
        {"method": "LMI (linearisation)", "d": lmi.get("d"), "delta": lmi.get("delta"),
         "status": f"linearisation only, {lmi.get('status') or 'n/a'}"},
    ]
    s.figures.append(ctx.figure(
        "tracking_bounds",
        figs.bounds_comparison(methods, simulated_rho=worst.get("limsup_rho"),
                               simulated_dphi=worst.get("limsup_dphi")),
        "Ultimate bounds d (on rho) and delta (on |dphi|) of (eq. 5) by each method (in colour: "
        "the proved bound of this loop; grey: a number that needs an assumption), beside the "
        "worst lim sup found by simulation (lines, circles of every "
        "Omega, an adversarial target with |u| <= W)."))
    s.table = [("certified d (method)", f"{_fmt(sec.get('d'))} ({sec.get('method')})"),
               ("certified delta", _fmt(sec.get("delta"))),
               ("feed-forward, W = reference.max_speed",
                f"{sec.get('feedforward')}, {_fmt(sec.get('W'))}")]
    for m in methods:
        s.table.append((m["method"], f"{m['status']}: d = {_fmt(m['d'])}, "
                                     f"delta = {_fmt(m['delta'])}"))
    s.table.append(("simulated worst lim sup rho / |dphi|",
                    f"{_fmt(worst.get('limsup_rho'))} / {_fmt(worst.get('limsup_dphi'))} "
                    f"({worst.get('where')})"))
    s.table.append(("certified / simulated", _fmt(sec.get("ratio_certified_to_simulated"))))
    sg = sec.get("formation_small_gain")
    if sg:
        s.table.append(("coupled formation loop, small-gain test (fallback of formation.closed_loop)",
                        f"loop gain {_fmt(sg.get('loop_gain'))} "
                        f"({'< 1: bound d = ' + _fmt(sg.get('d')) if sg.get('holds') else '>= 1: no certified bound for the coupled loop'})"))
    hz = sec.get("fig4_horizon")
    if hz:
        s.table.append(("Fig. 4 path, horizon bound",
                        f"T = {_fmt(hz.get('T'))}: |dP_r/dt| <= {_fmt(hz.get('W_T'))}, "
                        f"d(T) = {_fmt(hz.get('d_T'))}"))
    lv = _lyapunov_figure(ctx)
    if lv:
        s.figures.append(lv)
    s.data = {"check_section": sec, "methods": methods}
    return s


def _lyapunov_figure(ctx: _Context) -> str | None:
    """Level sets of the proved tracking certificate's Lyapunov function (V = rho / (W f) or
    V = rho p / (W beta), scaled so that V = 1 bounds the ultimate set) with the scenario's
    simulated error paths; None when either is not available."""
    from . import figures as figs

    fns, _ = _optional("cno_analysis.tracking.analysis", "certified_bound")
    run = ctx.cache.get("scenario_run")
    if fns is None or run is None or (ctx.checks.get("tracking") or {}).get("d") is None:
        return None   # no certificate of this loop (saturation, sampling): nothing to draw
    bound = fns[0](ctx.params.tracking, ctx.params.reference.max_speed)
    if bound.status != PASS or not bound.W > 0:
        return None
    paths = _error_paths(run)
    # Zoom on the ultimate bound: the paths enter from their (large) initial errors.
    rho_max = 6.0 * bound.d
    rg = np.linspace(0.0, rho_max, 160)
    pg = np.linspace(-math.pi, math.pi, 181)
    R, PH = np.meshgrid(rg, pg)
    V = bound.lyapunov(R, PH)
    what = ("rho / (W f(dphi)), the envelope certificate" if bound.kind == "envelope"
            else "rho p(dphi) / (W beta), the SOS certificate")
    return ctx.figure(
        "lyapunov_levels",
        figs.lyapunov_levels(rg, pg, V, 1.0, paths, bound_box=(bound.d, bound.delta)),
        f"Level sets of the proved Lyapunov function V = {what} (bold: V = 1, inside which "
        f"rho <= d = {bound.d:.4g} ultimately, for every target with |u| <= W, passes through "
        "the robot included), with the robots' simulated (rho, dphi) paths of this scenario, "
        "zoomed on 0 <= rho <= 6 d.")


def _scenario_key(p) -> tuple:
    d = params_mod.to_dict(p)
    return tuple(repr(d[k]) for k in ("scenario", "reference", "leader", "obstacles",
                                      "obstacle_avoidance"))


def _run_scenario(ctx: _Context, p, name: str, label: str) -> tuple[dict, list[str]]:
    from ..scenario import step_stability
    from ..simulate import simulate
    from . import sim_figures

    ctx.say(f"simulating {label} ({p.formation.n_robots} robots, {p.scenario.duration:g} s)")
    r = simulate(p, progress=ctx.progress)
    step_stability.attach(r)
    ctx.cache[f"{name}_run"] = r
    names = [ctx.figure(f"{name}_trajectories", sim_figures.trajectories(r),
                        f"{label}: trajectories (initial robots grey, final black, reference "
                        "bold, obstacles hatched)."),
             ctx.figure(f"{name}_spacing", sim_figures.spacing(r),
                        f"{label}: smallest pair distance and mean nearest-neighbour spacing "
                        "over time.")]
    return {"status": r.status, "message": r.message, "summary": r.summary,
            "warnings": list(r.warnings)}, names


def _examples_dir() -> Path:
    from ..resources import examples_dir

    return examples_dir()


def _section_scenario(ctx: _Context) -> Section:
    s = Section("scenario", "Simulation of this parameter set's scenario")
    fns, reason = _optional("cno_analysis.simulate", "simulate")
    if fns is None:
        s.available, s.reason = False, reason
        return s
    try:
        from . import sim_figures  # noqa: F401
    except ImportError as exc:
        s.available, s.reason = False, f"simulation figures not available ({exc})"
        return s
    data, names = _run_scenario(ctx, ctx.params, "scenario", "this scenario")
    s.figures = names
    s.table = _summary_rows(data)
    s.data = data
    return s


def _summary_rows(data: dict) -> list[tuple[str, str]]:
    sm = data["summary"]
    return [("status", f"{data['status']}: {data['message']}"),
            ("robots, duration", f"{sm['n_robots']}, {_fmt(sm['duration'])}"),
            ("smallest pair distance over the run", _fmt(sm["min_distance"])),
            ("final minimum spacing", _fmt(sm["final_min_spacing"])),
            ("final mean nearest spacing", _fmt(sm["final_mean_nearest_spacing"])),
            ("largest tracking error over the last 10%", _fmt(sm["max_tracking_error_final"])),
            ("collisions (pairs closer than 2 robot_radius)", _fmt(sm["collisions"])),
            ("obstacle intrusions", _fmt(sm["obstacle_intrusions"])),
            ("RK4 step", _step_row(sm.get("step_stability")))]


def _step_row(info: dict | None) -> str:
    """scenario.dt against the RK4 limits of the final configuration (step_stability.py)."""
    if info is None:
        return "not assessed (the run diverged)"
    limits = [f"{info['regime']}-reference limit {_fmt(info['rk4_dt_limit'])}"
              if info["rk4_dt_limit"] is not None else None,
              f"heading limit {_fmt(info['heading_dt_limit'])}"
              if info["heading_dt_limit"] is not None else None]
    verdict = "within" if info["within_limits"] else "EXCEEDS"
    return (f"dt = {_fmt(info['dt'])} {verdict} the stability limits at the final "
            f"configuration ({', '.join(x for x in limits if x) or 'none apply'})")


def _with_gains(example, p):
    """The example's scenario with this parameter set's potential, tracking and formation
    gains (the example keeps its number of robots)."""
    form = params_mod.to_dict_section(p.formation)
    form["n_robots"] = example.formation.n_robots
    return example.replace(potential=p.potential, tracking=p.tracking,
                           formation=form, reference={"max_speed": p.reference.max_speed})


def _section_paper_scenarios(ctx: _Context) -> Section:
    s = Section("paper_scenarios", "The paper's scenarios (Fig. 4-6) with these gains")
    fns, reason = _optional("cno_analysis.simulate", "simulate")
    if fns is None:
        s.available, s.reason = False, reason
        return s
    found = {n: _examples_dir() / f"{n}.toml" for n, _ in PAPER_SCENARIOS}
    missing = [f"examples/{n}.toml" for n, path in found.items() if not path.exists()]
    runs = {}
    own = _scenario_key(ctx.params)
    for name, label in PAPER_SCENARIOS:
        path = found[name]
        if not path.exists():
            continue
        example = params_mod.load(path)
        p = _with_gains(example, ctx.params)
        if _scenario_key(p) == own and p == ctx.params:
            runs[name] = {"same_as": "scenario"}
            s.text.append(f"{label}: this report's own scenario (above).")
            continue
        data, names = _run_scenario(ctx, p, name, label)
        runs[name] = data
        s.figures.extend(names)
        sm = data["summary"]
        s.table.append((label, f"{data['status']}; min distance {_fmt(sm['min_distance'])}, "
                               f"final mean nearest {_fmt(sm['final_mean_nearest_spacing'])}, "
                               f"collisions {sm['collisions']}, intrusions "
                               f"{sm['obstacle_intrusions']}"
                               + ("" if data["warnings"] == [] else
                                  f"; dt exceeds the RK4 limit: {data['warnings'][0]}")))
    if missing:
        s.text.append("not available: " + ", ".join(missing) + " (the simulator issue's "
                      "scenario files have not landed)")
        if not runs:
            s.available, s.reason = False, "no scenario file of the paper's figures exists yet"
    s.data = {"runs": runs, "missing": missing}
    return s


def _section_repair(ctx: _Context) -> Section:
    from ..repair.report_section import nearest_passing_set

    s = Section("nearest_passing_set", "Nearest passing set (cno-analysis repair)")
    ctx.say("searching the nearest passing set (time-boxed)")
    out = nearest_passing_set(ctx.params, ctx.check)
    s.text, s.table, s.data = out["text"], out["table"], out["data"]
    return s


SECTION_BUILDERS: list[tuple[str, Callable[[_Context], Section]]] = [
    ("verdict", _section_verdict),
    ("nearest_passing_set", _section_repair),
    ("audit", _section_audit),
    ("pair", _section_pair),
    ("theorem1", _section_theorem1),
    ("formation", _section_formation),
    ("scalability", _section_scalability),
    ("scenario", _section_scenario),
    ("tracking", _section_tracking),
    ("paper_scenarios", _section_paper_scenarios),
    ("checks", _section_checks),
]


def gather(params: Params, *, source: str | None = None,
           progress: Progress | None = None, paper_scenarios: bool = True,
           sweep: str | os.PathLike | None = None) -> Report:
    """Run ``check`` and every section's analysis; return the :class:`Report` (nothing written).

    A section whose analysis raises is kept, marked not available, with the error as reason:
    the report never shows numbers an analysis did not produce.

    Parameters
    ----------
    params : Params
        A whole parameter set.
    source : str, optional
        The parameter file's path, shown in the report.
    progress : callable, optional
        Called with one line per step (``[3/9] pair``), and with the simulator's progress line
        (:class:`cno_analysis.progress.Update` messages) during the scenario's run; ``None`` is
        silent.
    paper_scenarios : bool
        ``False`` leaves out the runs of the paper's Fig. 4-6 scenarios with these gains (the
        section then says so).
    sweep : path, optional
        The output directory of a ``cno-analysis sweep`` to embed as the ``sweep`` section
        (:mod:`.sweep_section`; checked first).

    Returns
    -------
    Report
        ``check`` (the :class:`~cno_analysis.check.CheckResult`), ``sections``, ``figures``
        (name -> PNG bytes); ``to_dict()`` is report.json.

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.
    InputError
        ``sweep`` is not a sweep's output directory.
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> r = gather(DEFAULT, paper_scenarios=False)            # doctest: +SKIP
    >>> r.check.verdict, len(r.figures)                       # doctest: +SKIP
    ('fail', 12)
    """
    params = require_params(params)
    progress = checked(progress)
    builders = list(SECTION_BUILDERS)
    if sweep is not None:
        from .sweep_section import check_sweep_dir, sweep_section

        sweep_dir = check_sweep_dir(sweep)
        # before the check list, which stays last
        builders.insert(len(builders) - 1,
                        ("sweep", lambda ctx: sweep_section(ctx, sweep_dir)))
    t0 = time.perf_counter()
    if progress:
        progress("running check")
    check = run_check(params)
    ctx = _Context(params, check, progress)
    sections = []
    for i, (key, build) in enumerate(builders):
        ctx.say(f"[{i + 1}/{len(builders)}] {key}")
        if key == "paper_scenarios" and not paper_scenarios:
            sections.append(Section(key, "The paper's scenarios (Fig. 4-6) with these gains",
                                    available=False, reason="left out of this report "
                                    "(paper_scenarios=False)"))
            continue
        try:
            sections.append(build(ctx))
            reraise_if_interrupted()   # Ctrl-C swallowed by a fallback inside the analysis
        except Exception as exc:  # noqa: BLE001 - a failed analysis is shown, never invented
            reraise_if_interrupted()
            last = traceback.extract_tb(exc.__traceback__)[-1]
            sections.append(Section(key, key, available=False,
                                    reason=f"the analysis raised {type(exc).__name__}: {exc} "
                                           f"({last.filename.rsplit('/', 1)[-1]}:{last.lineno})"))
    missing = [f"{x.title} ({x.reason})" for x in sections if not x.available]
    if missing and sections and sections[0].key == "verdict":
        sections[0].text.append("Sections not available in this report: " + "; ".join(missing))
        sections[0].data["not_available"] = missing
    return Report(params, source, check, sections, ctx.figures, ctx.captions,
                  time.perf_counter() - t0)


def write_report(report: Report, out_dir: str | os.PathLike) -> Path:
    """Write ``report`` to ``out_dir`` atomically (temporary directory, then rename).

    ``out_dir`` is replaced whole, so it must be new, empty or an earlier report
    (:func:`cno_analysis.outdir.check_output_dir`, checked again here because the directory may
    have changed while the report was gathered).

    Parameters
    ----------
    report : Report
        From :func:`gather`.
    out_dir : str or path
        The report's directory.

    Returns
    -------
    Path
        ``out_dir``, holding report.html, report.md, report.json and figures/.

    Raises
    ------
    InputError
        ``out_dir`` is refused by ``check_output_dir`` or cannot be written.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> out = write_report(gather(DEFAULT), "/tmp/cno-report")   # doctest: +SKIP
    >>> sorted(p.name for p in out.iterdir())                   # doctest: +SKIP
    ['figures', 'report.html', 'report.json', 'report.md']
    """
    import json

    from ..outdir import check_output_dir, current_umask
    from . import html, markdown

    out = check_output_dir(out_dir, kind="report", option="out_dir",
                           inputs=[report.source] if report.source else [])
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise InputError(f"{out}: cannot write the report: {exc}") from None
    old = None
    try:
        (tmp / "figures").mkdir()
        for name, png in report.figures.items():
            (tmp / "figures" / f"{name}.png").write_bytes(png)
        (tmp / "report.json").write_text(
            dumps(report.to_dict(), indent=1) + "\n", encoding="utf-8")
        (tmp / "report.md").write_text(markdown.render(report), encoding="utf-8")
        (tmp / "report.html").write_text(html.render(report), encoding="utf-8")
        # mkdtemp makes it 0700; give it the mode a plain mkdir would
        os.chmod(tmp, 0o777 & ~current_umask())
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=parent))
            os.rmdir(old)
            os.rename(out, old)
        try:
            os.rename(tmp, out)
            tmp = None
        except BaseException:
            if old is not None:
                # put the earlier report back; if even that fails, keep it under its
                # temporary name rather than delete it
                keep, old = old, None
                try:
                    os.rename(keep, out)
                except OSError:
                    pass
            raise
    except PermissionError as exc:
        raise InputError(f"{out}: cannot write the report: {exc}") from None
    finally:
        if tmp is not None:  # a failed or interrupted write leaves no temporary behind
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    return out


def build_report(params: Params, out_dir: str | os.PathLike, *,
                 progress: Progress | None = None, source: str | None = None,
                 paper_scenarios: bool = True,
                 sweep: str | os.PathLike | None = None) -> Report:
    """Gather the report of ``params`` and write it to ``out_dir`` (docs/interface.md s. 4).

    Parameters
    ----------
    params : Params
    out_dir : path
        Replaced whole (atomically) by the new report.
    progress : callable, optional
        As in :func:`gather` (the CLI passes one only when stderr is a terminal).
    source : str, optional
        The parameter file's path, shown in the report.
    paper_scenarios : bool
        Also run the paper's Fig. 4-6 scenarios (``examples/``) with these gains.
    sweep : path, optional
        Output directory of ``cno-analysis sweep`` to embed (its phase diagrams and counts, the
        ``sweep`` section).

    Returns
    -------
    Report
        What was written (:func:`gather`).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.
    InputError
        ``out_dir`` is refused (:func:`write_report`); checked only after the analyses, so a
        caller should check it first (the CLI does).
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    Not run here: a whole report takes about 15 s (``tests/test_report.py`` builds them).

    >>> from cno_analysis.params import DEFAULT
    >>> r = build_report(DEFAULT, "/tmp/cno-report")           # doctest: +SKIP
    >>> sorted(p.name for p in Path("/tmp/cno-report").iterdir())  # doctest: +SKIP
    ['figures', 'report.html', 'report.json', 'report.md']
    """
    report = gather(params, source=source, progress=progress, paper_scenarios=paper_scenarios,
                    sweep=sweep)
    write_report(report, out_dir)
    return report
