"""Report sections that run the simulator: this parameter set's scenario, the paper's
scenarios (Fig. 4-6) with these gains, and the nearest passing set (``repair``)."""

from __future__ import annotations

from pathlib import Path

from .. import params as params_mod
from .context import Context, fmt
from .section import Section

__all__ = ["section_scenario", "section_paper_scenarios", "section_repair", "PAPER_SCENARIOS"]

#: The paper's scenarios (examples/ files) run with the report's gains, in this order.
PAPER_SCENARIOS = (
    ("fig4_path", "Fig. 4: reference path P_r = (t, sin t^2)"),
    ("fig4_leader", "Fig. 4: leader following"),
    ("fig5_flocking", "Fig. 5: flocking of 20 robots at (0, 0)"),
    ("fig6_tunnel", "Fig. 6: five robots through a tunnel"),
)


def section_scenario(ctx: Context) -> Section:
    s = Section("scenario", "Simulation of this parameter set's scenario")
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
            ("robots, duration", f"{sm['n_robots']}, {fmt(sm['duration'])}"),
            ("smallest pair distance over the run", fmt(sm["min_distance"])),
            ("final minimum spacing", fmt(sm["final_min_spacing"])),
            ("final mean nearest spacing", fmt(sm["final_mean_nearest_spacing"])),
            ("largest tracking error over the last 10%", fmt(sm["max_tracking_error_final"])),
            ("collisions (pairs closer than 2 robot_radius)", fmt(sm["collisions"])),
            ("obstacle intrusions", fmt(sm["obstacle_intrusions"])),
            ("RK4 step", _step_row(sm.get("step_stability")))]


def _step_row(info: dict | None) -> str:
    """scenario.dt against the RK4 limits of the final configuration (step_stability.py)."""
    if info is None:
        return "not assessed (the run diverged)"
    limits = [f"{info['regime']}-reference limit {fmt(info['rk4_dt_limit'])}"
              if info["rk4_dt_limit"] is not None else None,
              f"heading limit {fmt(info['heading_dt_limit'])}"
              if info["heading_dt_limit"] is not None else None]
    verdict = "within" if info["within_limits"] else "EXCEEDS"
    return (f"dt = {fmt(info['dt'])} {verdict} the stability limits at the final "
            f"configuration ({', '.join(x for x in limits if x) or 'none apply'})")


def _scenario_key(p) -> tuple:
    d = params_mod.to_dict(p)
    return tuple(repr(d[k]) for k in ("scenario", "reference", "leader", "obstacles",
                                      "obstacle_avoidance"))


def _run_scenario(ctx: Context, p, name: str, label: str) -> tuple[dict, list[str]]:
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


def _with_gains(example, p):
    """The example's scenario with this parameter set's potential, tracking and formation
    gains (the example keeps its number of robots)."""
    form = params_mod.to_dict_section(p.formation)
    form["n_robots"] = example.formation.n_robots
    return example.replace(potential=p.potential, tracking=p.tracking,
                           formation=form, reference={"max_speed": p.reference.max_speed})


def section_paper_scenarios(ctx: Context) -> Section:
    s = Section("paper_scenarios", "The paper's scenarios (Fig. 4-6) with these gains")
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
        s.table.append((label, f"{data['status']}; min distance {fmt(sm['min_distance'])}, "
                               f"final mean nearest {fmt(sm['final_mean_nearest_spacing'])}, "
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


def section_repair(ctx: Context) -> Section:
    from ..repair.report_section import nearest_passing_set

    s = Section("nearest_passing_set", "Nearest passing set (cno-analysis repair)")
    ctx.say("searching the nearest passing set (time-boxed)")
    out = nearest_passing_set(ctx.params, ctx.check)
    s.text, s.table, s.data = out["text"], out["table"], out["data"]
    return s
