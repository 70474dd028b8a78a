"""Claim ``path_following``: the robots follow the reference path P_r = (t, sin t^2) while
keeping formation (Fig. 4, Sec. 4.1; proofs/claims.md).

Evidence: the simulator's run of ``examples/fig4_path.toml``: the formation centroid's distance
to P_r, the tracking errors rho, collisions and whether the sensing graph stays connected; the
reference speed, which grows without bound.
"""

from __future__ import annotations

import math

import numpy as np
from _scenarios import centroid_error, components, example, run_summary, simulator, tracking_error

from cno_analysis.prove import HOLDS_UNDER, REFUTED, ClaimVerdict, emit, unavailable

ID = "path_following"
STATEMENT = ("Sec. 4.1, Fig. 4: five robots randomly initialised on the left follow the reference "
             "path P_r = (t, sin t^2) 'in a good way while maintaining formation'.")
#: The first part of the run is the transient from the random start; judged after it.
TRANSIENT_FRACTION = 0.2


def main() -> ClaimVerdict:
    simulate, reason = simulator()
    if simulate is None:
        return unavailable(ID, STATEMENT, reason)
    p = example("fig4_path")
    if p is None:
        return unavailable(ID, STATEMENT, "examples/fig4_path.toml is not available")
    r = simulate(p)
    if r.status != "ok":
        return unavailable(ID, STATEMENT, f"the simulation did not complete: {r.message}",
                           run=run_summary(r))
    s_d = p.potential.sensing_distance
    after = r.t >= TRANSIENT_FRACTION * r.t[-1]
    cerr = centroid_error(r)
    rho = tracking_error(r)
    comps = np.array([components(P[:, :2], s_d) for P in r.state[after]])
    T = float(r.t[-1])
    ts = np.linspace(0.0, T, 20001)
    speed = np.sqrt(1.0 + (2.0 * ts * np.cos(ts ** 2)) ** 2)  # |dP_r/dt| of P_r = (t, sin t^2)
    evidence = {
        "scenario": "examples/fig4_path.toml", "run": run_summary(r), "horizon": T,
        "judged_after_t": float(TRANSIENT_FRACTION * T),
        "max_centroid_error": float(cerr[after].max()),
        "final_centroid_error": float(cerr[-1]),
        "max_rho_after_transient": float(rho[after].max()),
        "max_reference_speed": float(speed.max()),
        "max_reference_speed_over_gamma": float(speed.max() / p.tracking.gamma),
        "max_components_after_transient": int(comps.max()),
        "collisions": r.summary["collisions"],
    }
    if r.summary["collisions"] > 0 or comps.max() > 1:
        evidence["counterexample"] = {
            "scenario": "examples/fig4_path.toml", "seed": p.scenario.seed,
            "collisions": r.summary["collisions"],
            "max_components_after_transient": int(comps.max()),
            "rerun": "cno-analysis simulate examples/fig4_path.toml"}
        return ClaimVerdict(ID, STATEMENT, REFUTED, None, evidence,
                            summary=(f"the formation is not kept: {r.summary['collisions']} "
                                     f"collisions, up to {int(comps.max())} separate groups"))
    cond = (f"on a finite horizon only (simulated T = {T:g}): the reference speed reaches "
            f"{speed.max():.3g} by then and grows without bound, so no uniform bound of eq. 5 "
            f"applies; the centroid trails P_r by up to {cerr[after].max():.3g} and rho reaches "
            f"{rho[after].max():.3g} (of the order of speed/gamma = {speed.max() / p.tracking.gamma:.3g}); "
            f"the group stays connected without collisions")
    return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER, cond, evidence,
                        summary=(f"T = {T:g}: centroid error <= {cerr[after].max():.3g}, one "
                                 f"connected group, no collisions; error grows with "
                                 f"|dP_r/dt| (max {speed.max():.3g})"))


if __name__ == "__main__":
    emit(main())
