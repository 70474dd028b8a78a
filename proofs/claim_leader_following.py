"""Claim ``leader_following``: the robots follow a leader robot while maintaining formation
(Fig. 4, Sec. 4.1; proofs/claims.md).

Evidence: the simulator's run of ``examples/fig4_leader.toml`` (robot 0 is the leader): the
followers' distance to the leader, collisions and connectivity of the sensing graph.
"""

from __future__ import annotations

import numpy as np
from _scenarios import components, example, run_summary, simulator

from cno_analysis.prove import HOLDS_UNDER, REFUTED, ClaimVerdict, emit, unavailable

ID = "leader_following"
STATEMENT = ("Sec. 4.1, Fig. 4: with a leader robot that does not keep the formation, each robot "
             "follows the leader 'in a good way while maintaining formation'.")
TRANSIENT_FRACTION = 0.2


def main() -> ClaimVerdict:
    simulate, reason = simulator()
    if simulate is None:
        return unavailable(ID, STATEMENT, reason)
    p = example("fig4_leader")
    if p is None:
        return unavailable(ID, STATEMENT, "examples/fig4_leader.toml is not available")
    if not p.leader.enabled:
        return unavailable(ID, STATEMENT, "examples/fig4_leader.toml does not enable [leader]")
    r = simulate(p)
    if r.status != "ok":
        return unavailable(ID, STATEMENT, f"the simulation did not complete: {r.message}",
                           run=run_summary(r))
    s_d = p.potential.sensing_distance
    after = r.t >= TRANSIENT_FRACTION * r.t[-1]
    P = r.state[:, :, :2]
    lead = P[:, 0]
    follow_centroid = P[:, 1:].mean(axis=1)
    gap = np.linalg.norm(follow_centroid - lead, axis=1)
    far = np.linalg.norm(P[:, 1:] - lead[:, None], axis=2).max(axis=1)
    comps = np.array([components(X, s_d) for X in P[after]])
    evidence = {
        "scenario": "examples/fig4_leader.toml", "run": run_summary(r),
        "horizon": float(r.t[-1]),
        "max_follower_centroid_to_leader": float(gap[after].max()),
        "final_follower_centroid_to_leader": float(gap[-1]),
        "max_follower_distance_to_leader": float(far[after].max()),
        "max_components_after_transient": int(comps.max()),
        "collisions": r.summary["collisions"],
    }
    if r.summary["collisions"] > 0 or comps.max() > 1:
        evidence["counterexample"] = {"scenario": "examples/fig4_leader.toml",
                                      "seed": p.scenario.seed,
                                      "collisions": r.summary["collisions"],
                                      "max_components_after_transient": int(comps.max()),
                                      "rerun": "cno-analysis simulate examples/fig4_leader.toml"}
        return ClaimVerdict(ID, STATEMENT, REFUTED, None, evidence,
                            summary=(f"the group is not kept: {r.summary['collisions']} "
                                     f"collisions, up to {int(comps.max())} separate groups"))
    cond = (f"observed on the simulated run (T = {r.t[-1]:g}, seed {p.scenario.seed}): the "
            f"followers stay within {far[after].max():.3g} of the leader, one connected group, "
            f"no collisions")
    return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER, cond, evidence,
                        summary=(f"followers within {far[after].max():.3g} of the leader, "
                                 f"connected, no collisions"))


if __name__ == "__main__":
    emit(main())
