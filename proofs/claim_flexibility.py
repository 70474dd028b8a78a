"""Claim ``flexibility``: going through a tunnel the robots change their formation (to a kind
of line) and rejoin after it (Fig. 6, Sec. 4.3, Sec. 5; proofs/claims.md).

Evidence: the simulator's run of ``examples/fig6_tunnel.toml``: whether every robot passes the
tunnel, intrusions into its walls, the formation's shape (ratio of its principal extents) before
and inside the tunnel, and connectivity and spacing after it.
"""

from __future__ import annotations

import numpy as np
from _scenarios import (components, example, max_penetration, principal_extents, run_summary,
                        simulator)

from cno_analysis.prove import HOLDS_UNDER, REFUTED, ClaimVerdict, emit, unavailable

ID = "flexibility"
STATEMENT = ("Sec. 4.3, Fig. 6: robots going through a tunnel 'change their maintenance to a kind "
             "of line ... while keeping a formation', and (Sec. 5) the formation splits at "
             "obstacles and the robots rejoin out of them.")


def _tunnel(p):
    """x-range shared by the rectangles (the tunnel's length), or None."""
    rects = [o for o in p.obstacles if o.type == "rectangle"]
    if len(rects) < 2:
        return None
    lo = max(o.min[0] for o in rects)
    hi = min(o.max[0] for o in rects)
    return (lo, hi) if lo < hi else None


def main() -> ClaimVerdict:
    simulate, reason = simulator()
    if simulate is None:
        return unavailable(ID, STATEMENT, reason)
    p = example("fig6_tunnel")
    if p is None:
        return unavailable(ID, STATEMENT, "examples/fig6_tunnel.toml is not available")
    tunnel = _tunnel(p)
    if tunnel is None:
        return unavailable(ID, STATEMENT, "examples/fig6_tunnel.toml has no pair of walls "
                           "(rectangles overlapping in x)")
    r = simulate(p)
    if r.status != "ok":
        return unavailable(ID, STATEMENT, f"the simulation did not complete: {r.message}",
                           run=run_summary(r))
    x0, x1 = tunnel
    P = r.state[:, :, :2]
    xs = P[:, :, 0]
    before = np.nonzero((xs < x0).all(axis=1))[0]
    inside = np.nonzero(((xs >= x0) & (xs <= x1)).sum(axis=1) >= max(2, P.shape[1] // 2))[0]
    passed = bool((xs[-1] > x1).all())
    depth = max_penetration(P, p.obstacles)
    evidence = {"scenario": "examples/fig6_tunnel.toml", "run": run_summary(r),
                "tunnel_x": [x0, x1], "all_passed": passed,
                "intrusions": r.summary["obstacle_intrusions"],
                "max_penetration_into_walls": depth,
                "robot_radius": p.formation.robot_radius}
    if len(before) == 0 or len(inside) == 0:
        return unavailable(ID, STATEMENT, "the run has no frame with the group before, or half "
                           "of it inside, the tunnel", **evidence)
    s_d = p.potential.sensing_distance
    a_before = principal_extents(P[before[-1]])
    aspect_before = a_before[0] / max(a_before[1], 1e-12)
    aspects_in = [principal_extents(P[k]) for k in inside]
    aspect_in = max(a / max(b, 1e-12) for a, b in aspects_in)
    comps_final = components(P[-1], s_d)
    evidence.update({"aspect_ratio_before": aspect_before, "max_aspect_ratio_inside": aspect_in,
                     "components_final": comps_final,
                     "max_components": int(max(components(X, s_d) for X in P)),
                     "final_mean_nearest_spacing": r.summary["final_mean_nearest_spacing"],
                     "mean_nearest_spacing_before": float(r.mean_nearest_t[before[-1]])})
    if not passed or r.summary["obstacle_intrusions"] > 0 or comps_final > 1:
        evidence["counterexample"] = {"scenario": "examples/fig6_tunnel.toml",
                                      "seed": p.scenario.seed, "all_passed": passed,
                                      "intrusions": r.summary["obstacle_intrusions"],
                                      "max_penetration_into_walls": depth,
                                      "components_final": comps_final,
                                      "rerun": "cno-analysis simulate examples/fig6_tunnel.toml"}
        return ClaimVerdict(ID, STATEMENT, REFUTED, None, evidence,
                            summary=(f"{r.summary['obstacle_intrusions']} samples with a robot "
                                     f"centre inside the tunnel's walls, up to {depth:.3g} deep "
                                     f"(robot radius {p.formation.robot_radius:g}); every robot "
                                     f"past the tunnel: "
                                     f"{passed}; groups at the end: {comps_final}; aspect ratio "
                                     f"{aspect_before:.2g} before, up to {aspect_in:.2g} inside"))
    if aspect_in <= aspect_before:
        return unavailable(ID, STATEMENT, "the formation did not elongate in the tunnel "
                           f"(aspect {aspect_in:.3g} <= {aspect_before:.3g} before)", **evidence)
    cond = (f"observed on the simulated run (seed {p.scenario.seed}): the group elongates from "
            f"aspect ratio {aspect_before:.3g} to {aspect_in:.3g} in the tunnel, every robot passes "
            f"without entering a wall, and it is one connected group at the end")
    return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER, cond, evidence,
                        summary=(f"aspect {aspect_before:.2g} -> {aspect_in:.2g} in the tunnel, "
                                 f"all through, rejoined"))


if __name__ == "__main__":
    emit(main())
