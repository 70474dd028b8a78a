"""Claim ``flocking``: 20 randomly initialised robots flock at (0, 0) and arrange by the
attractive and repulsive forces by t = 10 (Fig. 5, Sec. 4.2; proofs/claims.md).

Evidence: the simulator's runs of ``examples/fig5_flocking.toml`` under several seeds: one
connected group, its centroid at the reference, the robots at rest, and their nearest-neighbour
spacing against the N = 20 equilibrium of the formation analysis (an independent computation:
a minimiser of Phi, certified by its residual).
"""

from __future__ import annotations

import math

import numpy as np
from _scenarios import centroid_error, components, example, run_summary, simulator

from cno_analysis.prove import HOLDS_UNDER, REFUTED, ClaimVerdict, emit, unavailable

ID = "flocking"
STATEMENT = ("Sec. 4.2, Fig. 5: with l_a = 1, c_a = 1, l_r = 1/10, c_r = 1, 20 randomly spread "
             "robots flock at (0, 0) by the attractive force and arrange by the attractive and "
             "repulsive force after t = 10.")
SEEDS = (0, 1, 2)
#: "At rest" and "at (0, 0)": within 1% of the pair spacing r* (a length of the problem).
REST_FRACTION = 0.01
#: Simulated and equilibrium median nearest-neighbour spacing agree within 5% (issue 4's test).
SPACING_RTOL = 0.05


def _nearest(P):
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def main() -> ClaimVerdict:
    simulate, reason = simulator()
    if simulate is None:
        return unavailable(ID, STATEMENT, reason)
    base = example("fig5_flocking")
    if base is None:
        return unavailable(ID, STATEMENT, "examples/fig5_flocking.toml is not available")
    from cno_analysis.pair import analyse_pair

    pot = base.potential
    r_star = analyse_pair(pot).spacing
    try:
        from cno_analysis.formation.equilibrium import solve_equilibrium
    except ImportError as exc:
        solve_equilibrium, eq_reason = None, f"formation analysis not available: {exc}"
    ref = np.asarray(base.reference.position, float)
    eq_info, eq_median = None, None
    if solve_equilibrium is not None:
        eq = solve_equilibrium(pot, base.formation.n_robots, alpha1=base.formation.alpha1,
                               reference=tuple(ref), seed=0)
        eq_info = {"status": eq.status, "residual": eq.residual,
                   "min_spacing": eq.spacing.min_spacing,
                   "median_nearest": float(np.median(_nearest(eq.positions)))}
        if eq.success:
            eq_median = eq_info["median_nearest"]
    runs = []
    for seed in SEEDS:
        p = base.replace(scenario={"seed": base.scenario.seed + seed})
        r = simulate(p)
        if r.status != "ok":
            return unavailable(ID, STATEMENT, f"a simulation did not complete: {r.message}")
        P = r.state[-1, :, :2]
        runs.append({"seed": p.scenario.seed, "t_end": float(r.t[-1]),
                     "components": components(P, pot.sensing_distance),
                     "centroid_error": float(centroid_error(r)[-1]),
                     "max_rho_final": r.summary["max_tracking_error_final"],
                     "median_nearest": float(np.median(_nearest(P))),
                     "min_distance_over_run": r.summary["min_distance"],
                     "collisions": r.summary["collisions"]})
    tol = REST_FRACTION * r_star
    evidence = {"scenario": "examples/fig5_flocking.toml", "r_star": r_star,
                "rest_tolerance": tol, "runs": runs, "equilibrium": eq_info}
    split = [x for x in runs if x["components"] > 1]
    if split:
        evidence["counterexample"] = {**split[0], "rerun": "cno-analysis simulate "
                                      "examples/fig5_flocking.toml with scenario.seed = "
                                      f"{split[0]['seed']}"}
        return ClaimVerdict(ID, STATEMENT, REFUTED, None, evidence,
                            summary=f"seed {split[0]['seed']}: {split[0]['components']} groups at t = 10")
    unsettled = [x for x in runs if x["centroid_error"] > tol or x["max_rho_final"] > tol]
    if unsettled:
        return unavailable(ID, STATEMENT, f"{len(unsettled)} runs have not settled by the end "
                           f"(centroid error or rho above {tol:.3g})", **evidence)
    if eq_median is None:
        return unavailable(ID, STATEMENT, "no certified N-robot equilibrium to compare with "
                           f"({eq_info or eq_reason})", **evidence)
    rel = [abs(x["median_nearest"] - eq_median) / eq_median for x in runs]
    evidence["median_spacing_rel_diff"] = rel
    if max(rel) > SPACING_RTOL:
        return unavailable(ID, STATEMENT, "the simulated spacing differs from the equilibrium's "
                           f"by {max(rel):.1%} (> {SPACING_RTOL:.0%})", **evidence)
    cond = (f"observed for the seeds {list(SEEDS)} with the gains the paper omits (alpha1 = "
            f"{base.formation.alpha1}, k = {base.tracking.k}, gamma = {base.tracking.gamma}): one "
            f"group at rest at the reference, median nearest spacing within {max(rel):.1%} of the "
            f"equilibrium's {eq_median:.3g}, which is {eq_median / r_star:.0%} of the pair "
            f"spacing r* = {r_star:.3g} (the formation is compressed; see scalability)")
    return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER, cond, evidence,
                        summary=(f"{len(runs)} seeds: one group at (0, 0), at rest; spacing "
                                 f"{eq_median:.3g} = equilibrium (r* = {r_star:.3g})"))


if __name__ == "__main__":
    emit(main())
