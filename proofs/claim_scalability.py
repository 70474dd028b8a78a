"""Claim ``scalability``: the formation is fully scalable, independent of the number of robots
(Sec. 5; proofs/claims.md).

Evidence: the scalability analysis (issue 4): H-stability of the pair energy (the Fourier test,
with a catastrophic witness when it fails), checked here against an independent quadrature of
the integral of u over the plane; and the equilibrium spacing against N for the paper's Fig. 5
set and, for contrast, an H-stable set.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import quad

from cno_analysis.params import DEFAULT
from cno_analysis.prove import REFUTED, HOLDS_UNDER, ClaimVerdict, emit, unavailable

ID = "scalability"
STATEMENT = ("Sec. 5: 'the framework is fully scalable for the distributed control that operates "
             "independently of the number of robots' (and the title's 'scalable formation').")
#: Robot counts of the curve (kept small: each point is a certified equilibrium).
NS = (2, 5, 10, 20, 50)
#: Our H-stable contrast: c_r l_r = 1.25 >= c_a l_a = 1 (reports/sources/h_stable.toml).
H_STABLE = {"c_a": 1.0, "l_a": 1.0, "c_r": 5.0, "l_r": 0.25, "sensing_distance": 4.0}


def _integral_of_u(pot) -> float:
    """Integral of u over the plane, 2 pi int_0^inf r u(r) dr, by quadrature of the model."""
    from cno_analysis.model import numeric as num

    reach = 12.0 * math.sqrt(max(pot.l_a, pot.l_r))
    val, _ = quad(lambda r: 2 * math.pi * r * float(num.radial(np.array([r]), pot)[0][0]),
                  0.0, reach, limit=200)
    return val


def _curve(pot, alpha1, pull=True):
    from cno_analysis.formation.scalability import spacing_curve

    c = spacing_curve(pot, alpha1, ns=NS, pull=pull)
    return c, {"exponent": c.exponent,
               "points": [{"n": p.n_robots, "status": p.status, "min_spacing": p.min_spacing,
                           "median_nearest_spacing": p.median_nearest_spacing}
                          for p in c.points]}


def main() -> ClaimVerdict:
    try:
        from cno_analysis.formation.scalability import CATASTROPHIC, h_stability
    except ImportError as exc:
        return unavailable(ID, STATEMENT, f"the scalability analysis (issue 4) is not "
                           f"available ({exc})")
    from cno_analysis.formation.equilibrium import CONVERGED

    paper = DEFAULT.potential
    ours = dataclasses.replace(paper, **H_STABLE)
    a1 = DEFAULT.formation.alpha1
    h_paper, h_ours = h_stability(paper), h_stability(ours)
    integral = _integral_of_u(paper)
    # The potential's own behaviour (no alpha1 pull: the pull confines any swarm and squeezes
    # it as N grows, H-stable or not), then with the pull of eq. 10 at the configured alpha1.
    curve_paper, cp = _curve(paper, a1, pull=False)
    curve_ours, co = _curve(ours, a1, pull=False)
    _, cp_pull = _curve(paper, a1, pull=True)
    _, co_pull = _curve(ours, a1, pull=True)
    evidence = {"fig5_set": {"h_stability": h_paper.to_dict(), "integral_u_quadrature": integral,
                             "spacing_vs_n_no_pull": cp, "spacing_vs_n_with_pull": cp_pull},
                "h_stable_set": {"parameters": H_STABLE, "h_stability": h_ours.to_dict(),
                                 "spacing_vs_n_no_pull": co, "spacing_vs_n_with_pull": co_pull},
                "alpha1": a1}
    if abs(integral - h_paper.integral_u) > 1e-6 * max(1.0, abs(integral)):
        return unavailable(ID, STATEMENT, "the quadrature of u disagrees with the closed form "
                           "of its integral", **evidence)
    conv = [p for p in curve_paper.points if p.status == CONVERGED]
    if len(conv) < 3:
        return unavailable(ID, STATEMENT, "too few certified equilibria on the curve",
                           **evidence)
    first, last = conv[0], conv[-1]
    shrink = last.median_nearest_spacing / first.median_nearest_spacing
    if h_paper.verdict == CATASTROPHIC and shrink < 0.5:
        evidence["counterexample"] = {
            "parameters": "the paper's Fig. 5 set (c_a = l_a = c_r = 1, l_r = 0.1), alpha1 = "
                          f"{a1}, s_d = {paper.sensing_distance}",
            "h_stability": h_paper.reason,
            "median_nearest_spacing": {first.n_robots: first.median_nearest_spacing,
                                       last.n_robots: last.median_nearest_spacing},
            "rerun": "python -c \"from cno_analysis.formation.scalability import spacing_curve; "
                     "from cno_analysis.params import DEFAULT; print(spacing_curve("
                     "DEFAULT.potential, 0.5, ns=(2, 5, 10, 20, 50), pull=False).to_dict())\""}
        evidence["holds_under"] = ("H-stability: c_r l_r >= c_a l_a (for l_r < l_a); the "
                                   f"H-stable set above keeps its spacing without the pull "
                                   f"(log-log slope {curve_ours.exponent:.3f}); with the pull of "
                                   f"eq. 10 every set is squeezed as N grows (slope "
                                   f"{co_pull['exponent']:.3f} for it)")
        return ClaimVerdict(
            ID, STATEMENT, REFUTED, None, evidence,
            summary=(f"the paper's Fig. 5 set is catastrophic ({h_paper.reason}); without the "
                     f"alpha1 pull its spacing falls from {first.median_nearest_spacing:.3g} "
                     f"(N = {first.n_robots}) to {last.median_nearest_spacing:.3g} "
                     f"(N = {last.n_robots}), log-log slope {curve_paper.exponent:.2f}, against "
                     f"{curve_ours.exponent:.2f} for an H-stable set"))
    if not h_paper.h_stable:
        return unavailable(ID, STATEMENT, "catastrophic by the Fourier test but the computed "
                           "spacing does not shrink over the N studied", **evidence)
    return ClaimVerdict(ID, STATEMENT, HOLDS_UNDER, "c_r l_r >= c_a l_a (H-stability)", evidence,
                        summary="H-stable: spacing kept as N grows")


if __name__ == "__main__":
    emit(main())
