"""Claim ``fig3_final_point``: from every start in 0 < x < 1.7, -1.7 < y < 0, a robot with
three fixed neighbours at (0, 0), (0.45, 0), (0, -0.45) arrives around (0.5, 0.5) (Fig. 3,
Sec. 3.1; proofs/claims.md).

Evidence: the formation analysis' basin map (issue 4) over a grid of starts, each end point
re-checked here as a rest point with the model's own N-robot force (a different code path from
the basin map's), and its distance to the printed point.
"""

from __future__ import annotations

import math

import numpy as np

from cno_analysis.params import DEFAULT
from cno_analysis.prove import HOLDS, REFUTED, ClaimVerdict, emit, unavailable

ID = "fig3_final_point"
STATEMENT = ("Sec. 3.1, Fig. 3: a robot started anywhere in 0 < x < 1.7, -1.7 < y < 0, with three "
             "neighbours fixed at (0, 0), (0.45, 0) and (0, -0.45), arrives at a point around "
             "(0.5, 0.5) and keeps a constant distance to the three.")
#: "Around (0.5, 0.5)": within 0.1, a fifth of the neighbours' spacing 0.45.
AROUND = 0.1
#: Grid of starts (open interval, as the basin map lays it out).
GRID = (9, 9)
#: A re-checked end point is at rest when the model's force on it is below this (forces here
#: are O(1); the basin map polishes to 1e-10).
REST_TOL = 1e-8


def main() -> ClaimVerdict:
    try:
        from cno_analysis.formation.fig3 import NEIGHBOURS, PAPER_POINT, basin_map
    except ImportError as exc:
        return unavailable(ID, STATEMENT, f"the Fig. 3 basin map (issue 4) is not available "
                           f"({exc})")
    from cno_analysis.model import numeric as num

    pot = DEFAULT.potential
    bm = basin_map(pot, *GRID)
    evidence = {"potential": {"c_a": pot.c_a, "l_a": pot.l_a, "c_r": pot.c_r, "l_r": pot.l_r,
                              "sensing_distance": pot.sensing_distance},
                "basin_map": bm.to_dict()}
    if bm.status != "pass":
        return unavailable(ID, STATEMENT, f"the basin map did not validate: {bm.message}",
                           **evidence)
    # Re-check every end point as a rest point: the force on the moving robot from the model's
    # N-robot Function (the three neighbours are fixed, so only robot 0's force matters).
    recheck = []
    for e in bm.endpoints:
        P = np.vstack([np.asarray(e.point), NEIGHBOURS])
        f0 = num.n_robot_force(P, pot)[0]
        recheck.append({"point": list(e.point), "force_norm": float(np.linalg.norm(f0))})
    evidence["recheck"] = recheck
    if any(r["force_norm"] > REST_TOL for r in recheck):
        return unavailable(ID, STATEMENT, "an end point is not a rest point of the model's "
                           "force", **evidence)
    far = [k for k in range(len(bm.starts))
           if bm.labels[k] < 0 or math.dist(bm.finals[k], PAPER_POINT) > AROUND]
    if not far:
        return ClaimVerdict(ID, STATEMENT, HOLDS, None, evidence,
                            summary=f"every start ends within {AROUND} of (0.5, 0.5)")
    k = far[0]
    main_end = bm.endpoints[0]
    evidence["counterexample"] = {
        "start": bm.starts[k].tolist(), "final": bm.finals[k].tolist(),
        "distance_to_(0.5,0.5)": float(math.dist(bm.finals[k], PAPER_POINT)),
        "starts_not_reaching_(0.5,0.5)": f"{len(far)} of {len(bm.starts)}",
        "rerun": "python -c \"from cno_analysis.formation.fig3 import basin_map; from "
                 "cno_analysis.params import DEFAULT; print(basin_map(DEFAULT.potential, 9, 9)"
                 ".to_dict())\""}
    return ClaimVerdict(
        ID, STATEMENT, REFUTED, None, evidence,
        summary=(f"{len(far)} of {len(bm.starts)} starts end away from (0.5, 0.5); "
                 f"{main_end.count} end at ({main_end.point[0]:.4f}, {main_end.point[1]:.4f}), "
                 f"{main_end.distance_to_mirror_point:.3f} from the mirror point (0.5, -0.5): "
                 f"the printed sign of y is likely wrong"))


if __name__ == "__main__":
    emit(main())
