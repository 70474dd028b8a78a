"""Report sections read off ``check``: the verdict, every check, the equation audit, the pair
equilibrium and Theorem 1 with the H-stability region."""

from __future__ import annotations

import dataclasses
import functools
import math
from types import SimpleNamespace

import numpy as np

from .. import params as params_mod
from ..formation.scalability import h_stability
from ..status import PASS
from .context import Context, fmt
from .section import Section

__all__ = ["section_verdict", "section_checks", "section_audit", "section_pair",
           "section_theorem1", "REGION_GRID", "H_GRID"]

#: Grid of the Theorem 1 region figure: c_r/c_a and l_r/l_a over four decades.
REGION_GRID = np.geomspace(1e-2, 1e2, 81)


def section_verdict(ctx: Context) -> Section:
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


def section_checks(ctx: Context) -> Section:
    s = Section("checks", "All checks")
    s.table = [(x.name, f"{x.status}: {x.detail}") for x in ctx.check.checks]
    s.data = {"checks": [x.to_dict() for x in ctx.check.checks]}
    return s


def section_audit(ctx: Context) -> Section:
    a = ctx.checks.get("audit")
    s = Section("audit", "Equation audit: eq. 6 against eq. 7")
    if a is None:
        s.available, s.reason = False, "the audit section of check is missing"
        return s
    s.text.append(a["explanation"])
    s.table = [("-grad(eq. 6) equals eq. 7", fmt(a["eq6_matches_eq7"])),
               ("attractive term sign", a["attractive_term_sign"]),
               ("repulsive term sign", a["repulsive_term_sign"]),
               ("max relative error, eq. 6 as printed", fmt(a["eq6_max_rel_error"])),
               ("max relative error, corrected potential", fmt(a["corrected_max_rel_error"])),
               ("samples", fmt(a["n_samples"])),
               ("potential used", a["potential_used"])]
    s.data = a
    return s


def section_pair(ctx: Context) -> Section:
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
    s.table = [("equilibrium exists", fmt(p["exists"])),
               ("r* (CasADi rootfinder)", fmt(r_star, 10)),
               ("r* (closed form)", fmt(p.get("closed_form_spacing"), 10)),
               ("relative difference", fmt(p.get("spacing_rel_error"), 3)),
               ("Hessian eigenvalues (radial, tangential)",
                "n/a" if ev is None else f"{fmt(ev[0])}, {fmt(ev[1], 3)}"),
               ("stable", fmt(p["stable"])),
               ("sensing distance s_d", fmt(s_d)),
               ("sensed at equilibrium (r* < s_d)", fmt(p["sensed_at_equilibrium"])),
               ("force jump at s_d", fmt(p.get("cutoff_force_jump"))),
               ("peak force", fmt(p.get("max_force")))]
    s.text.append("The tangential Hessian eigenvalue is zero: rotating the pair costs nothing, "
                  "so the distance settles while the bearing is free.")
    s.data = {**p, "curve": {"r": r[::8], "u": u[::8], "force": (-du)[::8]}}
    return s


#: Grid of the H-stability panel (each point is a full h_stability analysis, ~10 ms); an even
#: count keeps l_r = l_a (where the potential degenerates) off the grid.
H_GRID = np.geomspace(1e-2, 1e2, 20)


@functools.cache
def _h_region() -> tuple[np.ndarray, np.ndarray]:
    """H-stability over :data:`H_GRID` from the scalability analysis (cached: it does not
    depend on the parameter set, only on the ratios c_r/c_a and l_r/l_a)."""
    base = params_mod.PotentialParams(c_a=1.0, l_a=1.0, sensing_distance=math.inf)
    mask = np.zeros((len(H_GRID), len(H_GRID)), dtype=bool)
    for iy, yy in enumerate(H_GRID):
        for ix, xx in enumerate(H_GRID):
            if yy == 1.0:
                continue
            mask[iy, ix] = h_stability(dataclasses.replace(base, c_r=float(xx),
                                                           l_r=float(yy))).h_stable
    return H_GRID, mask


def section_theorem1(ctx: Context) -> Section:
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
    panels.append((hx, hx, h, "H-stable (no collapse as N grows)", "C0"))
    point = (pot.c_r / pot.c_a, pot.l_r / pot.l_a)
    s.figures.append(ctx.figure(
        "theorem1_region", figs.theorem1_region(panels, point=point),
        "Theorem 1's condition (left) and H-stability of the pair energy (right: the energy is "
        "bounded below by -B N, so the spacing does not collapse as N grows) in the "
        "(c_r/c_a, l_r/l_a) plane, each cell one parameter set analysed by the toolkit; the star "
        "is this parameter set."))
    s.table = [("c_r/c_a, l_r/l_a", f"{fmt(point[0])}, {fmt(point[1])}"),
               ("printed condition", fmt(t["printed"])),
               ("derived condition (stable pair equilibrium)", fmt(t["derived"])),
               ("equivalent", t.get("equivalent", "")),
               ("claim holds for an isolated pair (also r* < s_d)",
                fmt(t.get("claim_holds_for_pair")))]
    sc = ctx.checks.get("scalability")
    if sc is not None:
        s.table.append(("H-stable (scalability analysis)", f"{fmt(sc.get('h_stable'))}: "
                                                            f"{sc.get('reason', '')}"))
    s.text.extend(t.get("caveats", []))
    s.data = {**t, "point": point, "h_stable_available": True}
    return s
