"""Report sections of the formation: the equilibrium of N robots (eq. 10) and its spacing
against N (scalability)."""

from __future__ import annotations

import numpy as np

from ..formation.scalability import spacing_curve
from ..formation.spectrum import hessian_spectrum
from .context import Context, fmt
from .section import Section

__all__ = ["section_formation", "section_scalability"]


def section_formation(ctx: Context) -> Section:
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
    if len(P) and sec.get("status") == "converged":
        sp = hessian_spectrum(P, p.potential, sec["alpha1"], tuple(sec.get("reference", (0.0, 0.0))))
        if sp.eigenvalues is not None:
            ev = np.asarray(sp.eigenvalues, float)
        else:
            ev_note = f"spectrum by {sp.method}: only its extremes are known"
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
    s.table = [("status", fmt(sec.get("status"))),
               ("residual ||grad Phi||_inf (tolerance)",
                f"{fmt(sec.get('residual'), 3)} ({fmt(sec.get('residual_tolerance'), 3)})"),
               ("minimum spacing", fmt(sec.get("min_spacing"))),
               ("mean / median nearest-neighbour spacing",
                f"{fmt(sec.get('mean_nearest_spacing'))} / "
                f"{fmt(sec.get('median_nearest_spacing'))}"),
               ("required spacing 2 robot_radius", fmt(sec.get("required_spacing"))),
               ("safe separation", fmt(sec.get("safe_separation"))),
               ("stable (strict local minimum)", fmt(sec.get("stable"))),
               ("Hessian eigenvalues negative / zero / positive",
                f"{spec.get('negative')} / {spec.get('zero')} / {spec.get('positive')} "
                f"(projected {spec.get('projected_symmetry_modes')}, smallest "
                f"{fmt(spec.get('min_eigenvalue'), 3)})"),
               ("pairs within 5% of s_d", fmt(sec.get("n_cutoff_pairs"))),
               ("distinct minima seen", fmt(sec.get("distinct_minima")))]
    cl = sec.get("closed_loop")
    if isinstance(cl, dict):
        unmet = cl.get("local_conditions_unmet") or []
        s.table.append(("coupled loop (formation.closed_loop)",
                        f"{cl.get('method') or 'no certificate'}; tracking bound "
                        f"{fmt(cl.get('tracking_bound'))}; "
                        f"transverse rate {fmt(cl.get('transverse_rate'))}; RK4 step limit "
                        f"{fmt(cl.get('rk4_dt_limit'))}"
                        + (f"; local conditions not met: {'; '.join(map(str, unmet))}"
                           if unmet else "")))
    if ev_note:
        s.text.append(f"Hessian spectrum figure: {ev_note}.")
    s.data = {"check_section": {k: v for k, v in sec.items() if k != "starts"},
              "hessian_eigenvalues": ev}
    return s


def section_scalability(ctx: Context) -> Section:
    from . import figures as figs

    s = Section("scalability", "Scalability: spacing against N")
    sec = ctx.checks.get("scalability")
    if sec is None:
        s.available, s.reason = False, "the scalability section of check is not available"
        return s
    series = []
    curve = sec.get("curve")
    if curve:
        series.append(_series(curve, f"with the alpha1 = {fmt(curve['alpha1'])} pull"))
    if curve:
        ctx.say("spacing vs N without the alpha1 pull")
        ns = [pt["n_robots"] for pt in curve["points"]]
        free = spacing_curve(ctx.params.potential, ctx.params.formation.alpha1, ns, pull=False)
        series.append(_series(free.to_dict(), "pure potential (alpha1 -> inf)"))
    if series:
        s.figures.append(ctx.figure(
            "spacing_vs_n",
            figs.spacing_vs_n(series, robot_radius=ctx.params.formation.robot_radius,
                              r_star=ctx.checks.get("pair", {}).get("spacing")),
            "Equilibrium spacing (mean nearest neighbour, minimum) against the number of robots, "
            "with the pull of (eq. 10) toward a fixed reference and without it; each point is a "
            "converged equilibrium (hollow points did not converge)."))
    s.table = [("classification", fmt(sec.get("verdict"))),
               ("H-stable", fmt(sec.get("h_stable"))),
               ("why", fmt(sec.get("reason"))),
               ("integral of u over the plane", fmt(sec.get("integral_u"))),
               ("with the cut-off s_d, u 1{r < s_d}", f"{fmt(sec.get('with_cutoff'))}: "
                                                      f"{fmt(sec.get('with_cutoff_reason'))}"),
               ("the energy the swarm decreases, (u - u(s_d)) 1{r < s_d} (decides the check)",
                f"{fmt(sec.get('controller'))}: {fmt(sec.get('controller_reason'))}")]
    for ser in series:
        s.table.append((f"log-log slope of spacing vs N, {ser['label']}", fmt(ser["exponent"], 3)))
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
