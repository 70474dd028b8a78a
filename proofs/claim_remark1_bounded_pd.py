"""Claim ``remark1_bounded_pd``: P_d of (eq. 10) is bounded as long as P_r is (Remark 1;
proofs/claims.md).

Evidence: the largest pair force from the pair analysis against the closed-form bound; the
bound on F_i for N robots; and eq. 8's offset evaluated by the simulator's kernel, whose length
equals the robot's distance from the origin.
"""

from __future__ import annotations

import math

import numpy as np

from cno_analysis import pair
from cno_analysis.params import DEFAULT
from cno_analysis.prove import HOLDS_UNDER, ClaimVerdict, emit, unavailable

ID = "remark1_bounded_pd"
STATEMENT = ("Remark 1: P_di in (10) is bounded, since F_xi, F_yi, x_oi and y_oi are bounded, as "
             "long as P_r is chosen to be bounded.")
CONDITION = ("the robots' positions stay bounded: eq. 8 as printed rotates the absolute position, "
             "so |P_oi| = |P_i| and the remark assumes what it concludes (with the direction "
             "reading of eq. 8, |P_oi| = |P_r + alpha1 F_i - P_i| and the same applies); F_i is "
             "bounded by (N - 1) max|f|, a bound that grows with the number of sensed neighbours")


def _closed_form_force_bound(pot) -> float:
    """sup_r |f(r)| <= sum of the two terms' maxima: 2(c/l) r e^{-r^2/l} peaks at r = sqrt(l/2)
    with value c sqrt(2/(e l)) (proofs/claims.md, remark1_bounded_pd)."""
    return pot.c_a * math.sqrt(2 / (math.e * pot.l_a)) + pot.c_r * math.sqrt(2 / (math.e * pot.l_r))


def _offset_norms(rng) -> dict:
    try:
        from cno_analysis.simulate.kernels import obstacle_offset
    except ImportError as exc:
        return {"available": False, "reason": f"simulator kernels not available: {exc}"}
    f = obstacle_offset()
    worst = 0.0
    rows = []
    for scale in (1.0, 1e3, 1e6):
        for _ in range(20):
            P = rng.uniform(-1, 1, 2) * scale
            P_r = rng.uniform(-1, 1, 2)
            F = rng.uniform(-1, 1, 2)
            theta = rng.uniform(2.0, 2 * math.pi)
            angle = [math.cos(theta), math.sin(theta)] if "rot_o" in f.name_in() else theta
            P_o = np.asarray(f(P, P_r, F, angle, 1.0, DEFAULT.formation.alpha1)).ravel()
            worst = max(worst, abs(np.linalg.norm(P_o) - np.linalg.norm(P)) / np.linalg.norm(P))
        rows.append({"position_scale": scale, "P": P.tolist(), "P_o": P_o.tolist(),
                     "norm_P": float(np.linalg.norm(P)), "norm_P_o": float(np.linalg.norm(P_o))})
    return {"available": True, "max_rel_diff_norm_P_o_vs_norm_P": worst, "examples": rows}


def main() -> ClaimVerdict:
    pot = DEFAULT.potential
    a = pair.analyse_pair(pot)
    bound = _closed_form_force_bound(pot)
    n = DEFAULT.formation.n_robots
    offsets = _offset_norms(np.random.default_rng(0))
    evidence = {
        "max_pair_force_grid": a.max_force,
        "max_pair_force_closed_form_bound": bound,
        "n_robots": n,
        "formation_force_bound": (n - 1) * bound,
        "alpha1_times_bound": DEFAULT.formation.alpha1 * (n - 1) * bound,
        "eq8_offset_literal": offsets,
    }
    if not a.max_force <= bound * (1 + 1e-12):
        return unavailable(ID, STATEMENT, "the grid maximum exceeds the closed-form bound "
                           "(a numerical fault)", **evidence)
    if not offsets.get("available"):
        return unavailable(ID, STATEMENT, offsets["reason"], **evidence)
    if offsets["max_rel_diff_norm_P_o_vs_norm_P"] > 1e-12:
        return unavailable(ID, STATEMENT, "eq. 8's offset is not a rotation of P_i "
                           "(unexpected)", **evidence)
    return ClaimVerdict(
        ID, STATEMENT, HOLDS_UNDER, CONDITION, evidence,
        summary=(f"|f| <= {a.max_force:.4g} (closed-form bound {bound:.4g}), so |F_i| <= "
                 f"{(n - 1) * bound:.3g} for N = {n}; but |P_oi| = |P_i| exactly (eq. 8 as "
                 f"printed): P_d is bounded only if the robots' positions are bounded, "
                 f"which is what the remark sets out to show"))


if __name__ == "__main__":
    emit(main())
