"""Claim ``eq6_eq7_consistency``: eq. 7 is the negative gradient of eq. 6 (proofs/claims.md).

Decided by :func:`cno_analysis.audit.audit_equations` (CasADi differentiates eq. 6 as printed)
and one worked counterexample evaluated through the model's own Functions.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from cno_analysis import audit
from cno_analysis.check.audit_section import audit_data
from cno_analysis.model import symbolic as sym
from cno_analysis.params import DEFAULT
from cno_analysis.prove import HOLDS, REFUTED, ClaimVerdict, emit, unavailable

ID = "eq6_eq7_consistency"
STATEMENT = ("Sec. 3.1: 'From (6) we obtain F_i = -grad U_i = ...' (eq. 7): the force of eq. 7 is "
             "the negative gradient of the potential of eq. 6.")

#: Relative position of the worked counterexample: one robot 0.3 to the right of its
#: neighbour, inside the repulsive range of the Fig. 5 set (sqrt(l_r) ~ 0.32).
POINT = (0.3, 0.0)


def _minus_gradient(potential_fn: ca.Function) -> ca.Function:
    """-grad_d of a pair-potential Function (inputs d (2,), potential (4,)), by CasADi."""
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    return ca.Function("minus_grad", [d, theta], [-ca.gradient(potential_fn(d, theta), d)])


def main() -> ClaimVerdict:
    pot = DEFAULT.potential
    res = audit.audit_equations(pot)
    theta = sym.potential_vector(pot)
    d = np.array(POINT)
    neg_grad_eq6 = np.asarray(_minus_gradient(sym.pair_potential_eq6_printed())(d, theta)).ravel()
    eq7 = np.asarray(sym.pair_force_eq7_printed()(d, theta)).ravel()
    # Independent hand derivation (proofs/theorem1.md s. 1): -grad U6 - F7 = -(4 c_r/l_r) e^{-r^2/l_r} d.
    r2 = float(d @ d)
    predicted_gap = -(4 * pot.c_r / pot.l_r) * np.exp(-r2 / pot.l_r) * d
    gap = neg_grad_eq6 - eq7
    hand_agrees = bool(np.allclose(gap, predicted_gap, rtol=1e-12, atol=0.0))
    evidence = {
        "audit": audit_data(res),
        "hand_derivation": "-grad U6 - F7 = -(4 c_r/l_r) exp(-r^2/l_r) d (proofs/theorem1.md s. 1)",
        "hand_derivation_agrees": hand_agrees,
    }
    if not res.corrected_matches_eq7 or not hand_agrees:
        return unavailable(ID, STATEMENT, "the audit and the hand derivation disagree "
                           "(numerical fault)", **evidence)
    if res.eq6_matches_eq7:
        return ClaimVerdict(ID, STATEMENT, HOLDS, None, evidence,
                            summary="eq. 7 is -grad of eq. 6 as printed")
    evidence["counterexample"] = {
        "parameters": {"c_a": pot.c_a, "l_a": pot.l_a, "c_r": pot.c_r, "l_r": pot.l_r},
        "relative_position": list(POINT),
        "minus_grad_eq6": neg_grad_eq6.tolist(),
        "eq7": eq7.tolist(),
        "rerun": "python -c \"from cno_analysis.audit import audit_equations; "
                 "print(audit_equations())\"",
    }
    return ClaimVerdict(
        ID, STATEMENT, REFUTED, None, evidence,
        summary=(f"the {res.repulsive_term_sign} sign on the repulsive term: at d = {POINT}, "
                 f"-grad(eq. 6) = {np.round(neg_grad_eq6, 4).tolist()} but eq. 7 = "
                 f"{np.round(eq7, 4).tolist()}; u = c_r e^(-r^2/l_r) - c_a e^(-r^2/l_a) is consistent"))


if __name__ == "__main__":
    emit(main())
