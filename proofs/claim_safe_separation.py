"""Claim ``safe_separation``: the proposed formation ensures safe separation (abstract;
proofs/claims.md).

Evidence: the equilibrium's minimum pair distance against N (issue 4's spacing curve, each
point a certified equilibrium) for the paper's Fig. 5 set, against 2 robot_radius; the closest
pair of the first unsafe equilibrium is re-measured here from its positions.
"""

from __future__ import annotations

import numpy as np

from cno_analysis.params import DEFAULT
from cno_analysis.prove import HOLDS_UNDER, REFUTED, ClaimVerdict, emit, unavailable

ID = "safe_separation"
STATEMENT = ("Abstract: 'the proposed formation ensures safe separation and good cohesion "
             "performance among the robots'.")
NS = (2, 5, 10, 20, 30, 50)


def main() -> ClaimVerdict:
    try:
        from cno_analysis.formation.equilibrium import CONVERGED, solve_equilibrium
        from cno_analysis.formation.scalability import h_stability, spacing_curve
    except ImportError as exc:
        return unavailable(ID, STATEMENT, f"the scalability analysis (issue 4) is not "
                           f"available ({exc})")
    pot, form = DEFAULT.potential, DEFAULT.formation
    contact = 2 * form.robot_radius
    curve = spacing_curve(pot, form.alpha1, ns=NS)
    h = h_stability(pot)
    evidence = {"robot_radius": form.robot_radius, "contact_distance": contact,
                "alpha1": form.alpha1, "h_stability": h.verdict,
                "curve": [{"n": p.n_robots, "status": p.status, "min_spacing": p.min_spacing}
                          for p in curve.points]}
    n_bad = curve.first_unsafe(contact)
    if n_bad is None:
        if any(p.status != CONVERGED for p in curve.points):
            return unavailable(ID, STATEMENT, "not every equilibrium of the curve converged",
                               **evidence)
        if h.h_stable:
            return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER,
                                f"H-stable potential; checked to N = {NS[-1]}", evidence,
                                summary="no unsafe equilibrium found")
        return unavailable(ID, STATEMENT, f"no unsafe equilibrium up to N = {NS[-1]}, but the "
                           "potential is catastrophic (larger N will collapse)", **evidence)
    # with the spectrum: a counterexample must be a formation the swarm can rest in, not a saddle
    eq = solve_equilibrium(pot, n_bad, form.alpha1, seed=0, n_starts=1, spectrum=True)
    spec = eq.spectrum.to_dict() if eq.spectrum is not None else None
    P = eq.positions
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    evidence["counterexample"] = {
        "parameters": "the paper's Fig. 5 set with alpha1 = "
                      f"{form.alpha1}, s_d = {pot.sensing_distance}, robot_radius = "
                      f"{form.robot_radius}",
        "n_robots": n_bad, "status": eq.status, "residual": eq.residual,
        "stability": eq.stability, "stability_evidence": eq.stability_evidence,
        "hessian_negative_eigenvalues": spec["negative"] if spec else None,
        "all_positions": P.tolist(),
        "closest_pair": [int(i), int(j)], "distance": float(d[i, j]),
        "positions": P[[i, j]].tolist(),
        "rerun": f"python -c \"from cno_analysis.formation.equilibrium import solve_equilibrium; "
                 f"from cno_analysis.params import DEFAULT; e = solve_equilibrium("
                 f"DEFAULT.potential, {n_bad}, 0.5, n_starts=1); print(e.spacing)\""}
    if eq.status != CONVERGED or d[i, j] >= contact:
        return unavailable(ID, STATEMENT, "the unsafe equilibrium did not re-check", **evidence)
    if spec is None or spec["negative"] != 0 or eq.stability == "saddle":
        return unavailable(ID, STATEMENT, "the unsafe equilibrium is not shown to be a resting "
                           f"formation ({eq.stability}: {eq.stability_evidence})", **evidence)
    return ClaimVerdict(
        ID, STATEMENT, REFUTED, None, evidence,
        summary=(f"at N = {n_bad} the equilibrium of the Fig. 5 set has robots {d[i, j]:.3g} "
                 f"apart < 2 robot_radius = {contact:g} (a rest formation: no negative Hessian "
                 f"eigenvalue, {eq.stability}); the potential is {h.verdict}, so the spacing "
                 f"keeps shrinking with N"))


if __name__ == "__main__":
    emit(main())
