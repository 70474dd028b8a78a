"""Claim ``theorem1``: Theorem 1's condition makes each robot keep a constant distance
(proofs/claims.md, derivations in proofs/theorem1.md).

Evidence: (i) the printed condition, the literal power form and the derived condition against an
independent numerical search for a stable zero of u' on a grid of parameter sets; (ii) the sign
of u' on (0, s_d) for the Fig. 5 set; (iii) what the condition leaves out: the cut-off, and more
than two robots (from the formation analysis when it is available).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cno_analysis import pair
from cno_analysis.check.pair_section import SPACING_RTOL, pair_data
from cno_analysis.model import numeric as num
from cno_analysis.params import DEFAULT
from cno_analysis.prove import HOLDS_UNDER, ClaimVerdict, emit, unavailable

ID = "theorem1"
STATEMENT = ("Theorem 1: for l_a > l_r and (c_r l_a / (c_a l_r))^(l_a/l_r) > 1 in (6), each robot "
             "maintains a constant distance from the robots within the sensing area around it.")
CONDITION = ("for one isolated pair of robots (no other neighbours, no alpha1 pull), with the "
             "potential of eq. 7 (u = c_r e^(-r^2/l_r) - c_a e^(-r^2/l_a), not eq. 6 as printed) "
             "and r* < s_d: the distance converges to r* from any separation below s_d, while the "
             "pair's bearing stays free (zero tangential Hessian eigenvalue); with more robots "
             "the distances are the N-robot equilibrium's, not r*")

#: Grid of the dense comparison: c_r/c_a and l_r/l_a log-spaced over four decades each,
#: with c_a = l_a = 1 (the conditions depend on these ratios only, proofs/theorem1.md s. 2).
GRID = np.geomspace(1e-2, 1e2, 11)


def _numerical_stable_zero(potential) -> bool:
    """A sign change of u' from - to + on a fine radial grid (no closed form used)."""
    r_max = math.sqrt(700.0 * max(potential.l_a, potential.l_r))
    r = np.geomspace(1e-6 * r_max, r_max, 6000)
    _, du, _ = num.radial(r, potential)
    s = np.sign(du)
    return bool(np.any((s[:-1] < 0) & (s[1:] > 0)))


def _literal_power(potential) -> bool | None:
    """The printed inequality evaluated as printed, or None where the power overflows."""
    x = potential.c_r * potential.l_a / (potential.c_a * potential.l_r)
    try:
        return potential.l_a > potential.l_r and x ** (potential.l_a / potential.l_r) > 1
    except OverflowError:
        return None


def main() -> ClaimVerdict:
    base = DEFAULT.potential
    disagree, n_sets, n_literal, n_holds = [], 0, 0, 0
    for x in GRID:
        for y in GRID:
            if y == 1.0:
                continue
            pot = dataclasses.replace(base, c_a=1.0, l_a=1.0, c_r=float(x), l_r=float(y),
                                      sensing_distance=math.inf)
            a = pair.analyse_pair(pot)
            t = pair.theorem1(pot, a)
            numeric = _numerical_stable_zero(pot)
            lit = _literal_power(pot)
            n_sets += 1
            n_holds += t.printed
            n_literal += lit is not None
            if not (t.printed == t.derived == numeric) or (lit is not None and lit != t.printed):
                disagree.append({"c_r/c_a": x, "l_r/l_a": y, "printed": t.printed,
                                 "derived": t.derived, "numerical": numeric, "literal": lit})
    # (ii) Fig. 5 set: u' < 0 below r* and > 0 between r* and s_d.
    a = pair.analyse_pair(base)
    if not a.exists or a.spacing_rel_error is None or a.spacing_rel_error > SPACING_RTOL:
        return unavailable(ID, STATEMENT, "the pair analysis of the Fig. 5 set did not validate",
                           pair=pair_data(a))
    r = np.linspace(1e-4, base.sensing_distance, 20001)
    _, du, _ = num.radial(r, base)
    margin = 1e-6 * a.spacing
    below = r < a.spacing - margin
    above = r > a.spacing + margin
    monotone = bool(np.all(du[below] < 0) and np.all(du[above] > 0))
    # (iii) the cut-off: the same set with s_d just below r*.
    short = dataclasses.replace(base, sensing_distance=0.9 * a.spacing)
    a_short = pair.analyse_pair(short)
    t_short = pair.theorem1(short, a_short)
    evidence = {
        "grid": {"parameter_sets": n_sets, "printed_true": n_holds,
                 "literal_power_evaluated": n_literal, "disagreements": disagree},
        "fig5_pair": {"r_star": a.spacing, "closed_form": a.closed_form_spacing,
                      "hessian_eigenvalues": a.hessian_eigenvalues,
                      "sensing_distance": base.sensing_distance,
                      "du_negative_below_and_positive_above_r_star_on_(0,s_d)": monotone},
        "cutoff_counterexample": {"parameters": dataclasses.asdict(short),
                                  "printed_condition": t_short.printed,
                                  "r_star": a_short.spacing,
                                  "sensed_at_equilibrium": a_short.sensed_at_equilibrium},
    }
    evidence["more_robots"] = _more_robots(base)
    if disagree or not monotone or t_short.sensed:
        return unavailable(ID, STATEMENT, "the dense comparison or the sign check failed",
                           **evidence)
    return ClaimVerdict(
        ID, STATEMENT, HOLDS_UNDER, CONDITION, evidence,
        summary=(f"printed = derived = numerical search on {n_sets} sets; Fig. 5 pair settles at "
                 f"r* = {a.spacing:.4f} < s_d; but with s_d = {short.sensing_distance:.3f} the "
                 f"condition holds and the pair is not sensed at r*"))


def _more_robots(potential) -> dict:
    """Four robots in the pure-potential limit cannot all sit at r*: their distances differ."""
    try:
        from cno_analysis.formation.equilibrium import solve_equilibrium
    except ImportError as exc:
        return {"available": False, "reason": f"formation analysis not available: {exc}"}
    eq = solve_equilibrium(potential, 4, alpha1=math.inf, seed=0)
    if not eq.success:
        return {"available": True, "status": eq.status, "message": eq.message}
    P = eq.positions
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)[np.triu_indices(4, 1)]
    sensed = d[d < potential.sensing_distance]
    return {"available": True, "status": eq.status, "residual": eq.residual,
            "n_robots": 4, "alpha1": "inf", "sensed_pair_distances": np.sort(sensed).tolist(),
            "r_star": pair.analyse_pair(potential).spacing}


if __name__ == "__main__":
    emit(main())
