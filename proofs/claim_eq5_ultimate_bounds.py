"""Claim ``eq5_ultimate_bounds``: lim rho <= d and lim |dphi| <= delta, with d and delta made
arbitrarily small by k and gamma, as long as P_d is bounded (eq. 5; proofs/claims.md).

Evidence (proofs/tracking.md s. 2, 6): for exact feed-forward at several gamma (k = gamma),
the envelope certificate proved in interval arithmetic for every target with |u| <= W,
targets that pass through the robot included, against the exact worst case (the pass-through
envelope, an ODE integration with no Lyapunov function) and the pursuit-and-pass-through
adversary simulated on the full unicycle; without feed-forward the rho p certificate (the
cosine-series LP of proofs/tracking.md s. 6a, else the SOS program) at the default gains. delta: a target can always force rho = 0 and pass, after which dphi restarts at
pi, so no delta < pi holds for W > 0; delta -> 0 only if no target passes through the robot.
"""

from __future__ import annotations

import dataclasses
import math

from cno_analysis.params import DEFAULT
from cno_analysis.prove import HOLDS_UNDER, ClaimVerdict, emit, unavailable

ID = "eq5_ultimate_bounds"
STATEMENT = ("Sec. 2.2, eq. 5: as long as P_di is bounded, lim rho_i <= d and lim |dphi_i| <= delta "
             "for some d, delta > 0 that can be made arbitrarily small with an appropriate choice "
             "of k and gamma.")
#: Gains of the sweep that shows d -> 0 (k = gamma, W = reference.max_speed).
GAMMAS = (2.5, 5.0, 10.0)
#: The certified d may exceed the exact worst case by at most this (the envelope LP: 1-3 %).
CLOSE_RTOL = 0.10


def main() -> ClaimVerdict:
    try:
        from cno_analysis.tracking.adversary import passthrough_run
        from cno_analysis.tracking.bounds import passthrough_worst_case
        from cno_analysis.tracking.analysis import certified_bound
    except ImportError as exc:
        return unavailable(ID, STATEMENT, f"the tracking analysis is not available ({exc})")
    W = DEFAULT.reference.max_speed
    sweep = []
    for g in GAMMAS:
        tr = dataclasses.replace(DEFAULT.tracking, k=g, gamma=g, feedforward="exact")
        b = certified_bound(tr, W)
        worst = passthrough_worst_case(g, g, W)[0]
        sim = passthrough_run(tr, W, cycles=2)
        sweep.append({"gamma": g, "k": g, "W": W, "status": b.status, "d": b.d,
                      "delta": b.delta, "d_exact_worst": worst,
                      "d_simulated_passthrough": sim["limsup_rho"],
                      "dphi_after_pass": sim["limsup_dphi"],
                      "d_if_no_pass_W_over_gamma": W / g, "message": b.message})
    noff = certified_bound(DEFAULT.tracking.__class__(**{**dataclasses.asdict(DEFAULT.tracking),
                                                         "feedforward": "none"}), W)
    evidence = {"exact_feedforward": sweep,
                "no_feedforward": {"k": DEFAULT.tracking.k, "gamma": DEFAULT.tracking.gamma,
                                   "W": W, "status": noff.status, "d": noff.d,
                                   "delta": noff.delta, "message": noff.message}}
    bad = [s for s in sweep if s["status"] != "pass" or s["d"] is None]
    if bad:
        return unavailable(ID, STATEMENT, f"{len(bad)} certificates were not proved", **evidence)
    unsound = [s for s in sweep if s["d"] < max(s["d_exact_worst"], s["d_simulated_passthrough"])
               * (1 - 1e-6)]
    if unsound:
        return unavailable(ID, STATEMENT, "a certified d is below the exact worst case (a "
                           "soundness fault)", **evidence)
    loose = [s for s in sweep if s["d"] > s["d_exact_worst"] * (1 + CLOSE_RTOL)]
    dg = [s["d"] * s["gamma"] / W for s in sweep]
    evidence["d_times_gamma_over_W"] = dg
    decreasing = all(a["d"] > b["d"] for a, b in zip(sweep, sweep[1:]))
    if not decreasing or loose:
        return unavailable(ID, STATEMENT, "the certified d does not fall like 1/gamma",
                           **evidence)
    noff_note = (f"without feed-forward (w = k dphi) the certified d = {noff.d:.3g} at the default "
                 f"gains" if noff.status == "pass" else
                 f"without feed-forward nothing is certified ({noff.message})")
    pass_dphi = min(s["dphi_after_pass"] for s in sweep)
    cond = (f"the target's velocity is bounded, |dP_d/dt| <= W (bounded position is not enough); "
            f"then d can be made small: with exact feed-forward and k = gamma the proved "
            f"d = {sweep[0]['d']:.3g}, ..., {sweep[-1]['d']:.3g} for gamma = {GAMMAS[0]:g}, ..., "
            f"{GAMMAS[-1]:g} (d gamma / W = {min(dg):.3f}-{max(dg):.3f}; the exact worst case, "
            f"a target passing through the robot every cycle, is "
            f"{sweep[0]['d_exact_worst'] * sweep[0]['gamma'] / W:.4f} W / gamma for k = gamma, not W / gamma). "
            f"delta cannot: a target can always reach the robot and pass through it, after which "
            f"|dphi| restarts at pi (simulated: {pass_dphi:.4f}), so lim sup |dphi| = pi for every "
            f"k, gamma when W > 0; delta -> 0 only if no target passes through the robot "
            f"(rho stays > 0). {noff_note}")
    return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER, cond, evidence,
                        summary=(f"d holds and shrinks like 1/gamma (proved d = "
                                 f"{sweep[1]['d']:.4g} >= exact worst {sweep[1]['d_exact_worst']:.4g}"
                                 f" at gamma = {GAMMAS[1]:g}); delta = pi, not small, because a "
                                 f"target can pass through the robot (delta -> 0 needs rho > 0)"))


if __name__ == "__main__":
    emit(main())
