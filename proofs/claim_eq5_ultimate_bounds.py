"""Claim ``eq5_ultimate_bounds``: lim rho <= d and lim |dphi| <= delta, with d and delta made
arbitrarily small by k and gamma, as long as P_d is bounded (eq. 5; proofs/claims.md).

Evidence: the tracking analysis (issue 5): SOS certificates of the ultimate bound on rho for a
target of speed <= W, each re-validated without the solver (``status == "pass"`` only then),
for exact feed-forward at several gamma (against the closed form W/gamma) and without
feed-forward at the Fig. 5 gains; delta from the heading dynamics dphi' = -k dphi.
"""

from __future__ import annotations


from cno_analysis.params import DEFAULT
from cno_analysis.prove import HOLDS_UNDER, ClaimVerdict, emit, unavailable

ID = "eq5_ultimate_bounds"
STATEMENT = ("Sec. 2.2, eq. 5: as long as P_di is bounded, lim rho_i <= d and lim |dphi_i| <= delta "
             "for some d, delta > 0 that can be made arbitrarily small with an appropriate choice "
             "of k and gamma.")
#: Speed gains of the sweep that shows d -> 0 (k = 5 throughout, W = reference.max_speed).
GAMMAS = (2.5, 5.0, 10.0)
#: The certified d may exceed the tight closed form W/gamma by at most this (issue 5: 10%).
CLOSE_RTOL = 0.10


def main() -> ClaimVerdict:
    try:
        from cno_analysis.certify.sos import certify_ultimate_bound
        from cno_analysis.tracking.bounds import exact_feedforward_bound
        from cno_analysis.tracking.error_dynamics import polar_polynomial_data
    except ImportError as exc:
        return unavailable(ID, STATEMENT, f"the tracking analysis (issue 5) is not available "
                           f"({exc})")
    W = DEFAULT.reference.max_speed
    k = DEFAULT.tracking.k
    sweep = []
    for g in GAMMAS:
        data = polar_polynomial_data(k, g, 1.0)
        cert = certify_ultimate_bound(data.F, data.G, W, k, g, feedforward=1.0)
        d_cf, delta_cf = exact_feedforward_bound(W, g)
        sweep.append({"gamma": g, "k": k, "W": W, "status": cert.status, "d_sos": cert.d,
                      "delta_sos": cert.delta, "d_closed_form": d_cf,
                      "delta_closed_form": delta_cf, "message": cert.message})
    data = polar_polynomial_data(k, DEFAULT.tracking.gamma, 0.0)
    noff = certify_ultimate_bound(data.F, data.G, W, k, DEFAULT.tracking.gamma, feedforward=0.0)
    evidence = {"exact_feedforward": sweep,
                "no_feedforward": {"k": k, "gamma": DEFAULT.tracking.gamma, "W": W,
                                   "status": noff.status, "d_sos": noff.d, "delta_sos": noff.delta,
                                   "message": noff.message}}
    bad = [s for s in sweep if s["status"] != "pass" or s["d_sos"] is None]
    if bad:
        return unavailable(ID, STATEMENT, f"{len(bad)} SOS certificates did not validate",
                           **evidence)
    unsound = [s for s in sweep if s["d_sos"] < s["d_closed_form"] * (1 - 1e-9)]
    loose = [s for s in sweep if s["d_sos"] > s["d_closed_form"] * (1 + CLOSE_RTOL)]
    if unsound:
        return unavailable(ID, STATEMENT, "a certified d is below the tight closed form W/gamma "
                           "(a soundness fault)", **evidence)
    dg = [s["d_sos"] * s["gamma"] for s in sweep]
    evidence["d_times_gamma"] = dg
    decreasing = all(a["d_sos"] > b["d_sos"] for a, b in zip(sweep, sweep[1:]))
    if not decreasing or loose:
        return unavailable(ID, STATEMENT, "the certified d does not fall like W/gamma",
                           **evidence)
    noff_note = (f"without feed-forward (w = k dphi) the certified d = {noff.d:.3g} at gamma = "
                 f"{DEFAULT.tracking.gamma:g} but no heading bound below pi is certified"
                 if noff.status == "pass" else
                 f"without feed-forward nothing is certified ({noff.message})")
    cond = (f"the target's velocity is bounded, |dP_d/dt| <= W (bounded position is not enough: "
            f"a bounded target that oscillates ever faster outruns any fixed gains), and the "
            f"feed-forward is exact: then dphi' = -k dphi gives delta -> 0 and the certified "
            f"d = {sweep[0]['d_sos']:.3g}, ..., {sweep[-1]['d_sos']:.3g} for gamma = "
            f"{GAMMAS[0]:g}, ..., {GAMMAS[-1]:g} (d gamma / W = {min(dg) / W:.3f}-{max(dg) / W:.3f}, "
            f"the closed form W/gamma is tight); {noff_note}")
    return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER, cond, evidence,
                        summary=(f"exact feed-forward: SOS d = {sweep[1]['d_sos']:.4g} vs W/gamma "
                                 f"= {sweep[1]['d_closed_form']:.4g} at gamma = {GAMMAS[1]:g}, "
                                 f"d ~ 1/gamma, delta = 0; needs bounded |dP_d/dt|, not bounded "
                                 f"P_d"))


if __name__ == "__main__":
    emit(main())
