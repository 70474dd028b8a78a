"""Report section of the tracking loop: the ultimate bounds of eq. 5 by each method, and the
proved certificate's Lyapunov level sets with the scenario's simulated error paths."""

from __future__ import annotations

import math

import numpy as np

from ..status import PASS
from ..tracking.analysis import certified_bound
from .context import Context, fmt
from .section import Section

__all__ = ["section_tracking", "lyapunov_figure"]


def section_tracking(ctx: Context) -> Section:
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
    s.table = [("certified d (method)", f"{fmt(sec.get('d'))} ({sec.get('method')})"),
               ("certified delta", fmt(sec.get("delta"))),
               ("feed-forward, W = reference.max_speed",
                f"{sec.get('feedforward')}, {fmt(sec.get('W'))}")]
    for m in methods:
        s.table.append((m["method"], f"{m['status']}: d = {fmt(m['d'])}, "
                                     f"delta = {fmt(m['delta'])}"))
    s.table.append(("simulated worst lim sup rho / |dphi|",
                    f"{fmt(worst.get('limsup_rho'))} / {fmt(worst.get('limsup_dphi'))} "
                    f"({worst.get('where')})"))
    s.table.append(("certified / simulated", fmt(sec.get("ratio_certified_to_simulated"))))
    sg = sec.get("formation_small_gain")
    if sg:
        s.table.append(("coupled formation loop, small-gain test (fallback of formation.closed_loop)",
                        f"loop gain {fmt(sg.get('loop_gain'))} "
                        f"({'< 1: bound d = ' + fmt(sg.get('d')) if sg.get('holds') else '>= 1: no certified bound for the coupled loop'})"))
    hz = sec.get("fig4_horizon")
    if hz:
        s.table.append(("Fig. 4 path, horizon bound",
                        f"T = {fmt(hz.get('T'))}: |dP_r/dt| <= {fmt(hz.get('W_T'))}, "
                        f"d(T) = {fmt(hz.get('d_T'))}"))
    lv = lyapunov_figure(ctx)
    if lv:
        s.figures.append(lv)
    s.data = {"check_section": sec, "methods": methods}
    return s


def lyapunov_figure(ctx: Context) -> str | None:
    """Level sets of the proved tracking certificate's Lyapunov function (V = rho / (W f) or
    V = rho p / (W beta), scaled so that V = 1 bounds the ultimate set) with the scenario's
    simulated error paths; None when either is not available."""
    from . import figures as figs

    run = ctx.cache.get("scenario_run")
    if run is None or (ctx.checks.get("tracking") or {}).get("d") is None:
        return None   # no certificate of this loop (saturation, sampling): nothing to draw
    bound = certified_bound(ctx.params.tracking, ctx.params.reference.max_speed)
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


def _error_paths(run, max_paths: int = 20):
    """(rho, dphi) of each robot over a run, from its recorded states and desired points."""
    P, phi, Pd = run.state[:, :, :2], run.state[:, :, 2], run.desired
    e = Pd - P
    rho = np.hypot(e[..., 0], e[..., 1])
    bearing = np.arctan2(e[..., 1], e[..., 0])
    dphi = np.arctan2(np.sin(bearing - phi), np.cos(bearing - phi))
    step = max(1, rho.shape[1] // max_paths)
    return [np.column_stack([rho[:, i], dphi[:, i]]) for i in range(0, rho.shape[1], step)]
