"""Claim ``eq8_frame_dependence``: eq. 8 turns the robot's direction of travel, whatever the
inertial frame (proofs/claims.md).

Evidence: the desired point of (eq. 10) with eq. 8's offset, computed by the model's
``desired_point`` Function and the simulator's ``obstacle_offset`` kernel, for one physical
situation written in two frames whose origins differ by b; and, as the rerunnable
counterexample, a short simulated obstacle encounter and the same run translated by b.
"""

from __future__ import annotations

import math

import numpy as np

from cno_analysis.model import symbolic as sym
from cno_analysis.params import DEFAULT
from cno_analysis.prove import HOLDS, REFUTED, ClaimVerdict, emit, unavailable

ID = "eq8_frame_dependence"
STATEMENT = ("Sec. 3.2, eq. 8: after meeting an obstacle 'the velocity direction is adjusted "
             "randomly in the direction of the reference path', by rotating (x_i, y_i); the rule "
             "should not depend on where the inertial frame's origin is.")

#: One robot meeting an obstacle (the situation is arbitrary; any b != 0 shows the effect).
P = np.array([1.0, 0.5])
P_R = np.array([2.0, 0.0])
F = np.array([0.1, -0.2])
THETA = 3.0
SHIFT = np.array([10.0, -4.0])
#: Translation of the simulated counterexample; the run is 4 s of 3 robots passing one circle.
SIM_SHIFT = (5.0, 2.0)
#: A translated run agrees with the original to this (rounding of |P| ~ 10 over 400 RK4 steps).
SAME_TOL = 1e-8


def _angle_input(offset_fn, theta):
    """The kernel's angle input: theta itself or (cos theta, sin theta), by its input name."""
    names = offset_fn.name_in()
    return [math.cos(theta), math.sin(theta)] if "rot_o" in names else theta


def _desired(P, P_r, F, theta, literal, alpha1, alpha2, offset_fn):
    P_o = offset_fn(P, P_r, F, _angle_input(offset_fn, theta), literal, alpha1)
    return np.asarray(sym.desired_point()(P_r, F, 1.0, P_o, alpha1, alpha2)).ravel()


def _frame_gap(offset_fn, literal: float) -> np.ndarray:
    a1, a2 = DEFAULT.formation.alpha1, DEFAULT.formation.alpha2
    in_a = _desired(P, P_R, F, THETA, literal, a1, a2, offset_fn)
    in_b = _desired(P + SHIFT, P_R + SHIFT, F, THETA, literal, a1, a2, offset_fn) - SHIFT
    return in_b - in_a


def _scenario(shift, mode):
    from cno_analysis.params import Obstacle
    b = np.asarray(shift, dtype=float)
    q0 = [[-1.0 + b[0], 0.2 + b[1], 0.0], [-1.2 + b[0], -0.2 + b[1], 0.0],
          [-1.5 + b[0], 0.0 + b[1], 0.0]]
    return DEFAULT.replace(
        scenario={"duration": 4.0, "dt": 0.01, "seed": 3, "initial_state": q0},
        reference={"type": "line", "position": [(-0.5 + b[0]), b[1]], "velocity": [1.0, 0.0]},
        obstacles=[{"type": "circle", "center": [1.0 + b[0], b[1]], "radius": 0.3}],
        obstacle_avoidance={"mode": mode},
    )


def _simulated(shift) -> dict:
    try:
        from cno_analysis.simulate import simulate
    except ImportError as exc:
        return {"available": False, "reason": f"simulator not available: {exc}"}
    out = {"available": True, "shift": list(shift)}
    for mode in ("literal", "direction"):
        r0 = simulate(_scenario((0.0, 0.0), mode))
        r1 = simulate(_scenario(shift, mode))
        if r0.status != "ok" or r1.status != "ok":
            out[mode] = {"status": [r0.status, r1.status], "message": [r0.message, r1.message]}
            continue
        back = r1.state[-1, :, :2] - np.asarray(shift)
        gap = float(np.max(np.linalg.norm(back - r0.state[-1, :, :2], axis=1)))
        out[mode] = {"encounters": [r0.encounters, r1.encounters],
                     "final_positions": r0.state[-1, :, :2].tolist(),
                     "final_positions_translated_back": back.tolist(),
                     "max_final_position_gap": gap}
    return out


def main() -> ClaimVerdict:
    try:
        from cno_analysis.simulate.kernels import obstacle_offset
    except ImportError as exc:
        return unavailable(ID, STATEMENT, f"the simulator's eq. 8 kernel is not available: {exc}")
    f = obstacle_offset()
    gap_literal = _frame_gap(f, 1.0)
    gap_direction = _frame_gap(f, 0.0)
    # Hand derivation: P_oi' = R(P_i + b), so the physical desired point moves by alpha2 R(theta) b.
    c, s = math.cos(THETA), math.sin(THETA)
    predicted = DEFAULT.formation.alpha2 * np.array([[c, s], [-s, c]]) @ SHIFT
    evidence = {
        "situation": {"P_i": P.tolist(), "P_r": P_R.tolist(), "F_i": F.tolist(),
                      "theta": THETA, "alpha1": DEFAULT.formation.alpha1,
                      "alpha2": DEFAULT.formation.alpha2, "frame_shift_b": SHIFT.tolist()},
        "desired_point_gap_literal": gap_literal.tolist(),
        "predicted_gap_alpha2_R_b": predicted.tolist(),
        "desired_point_gap_direction": gap_direction.tolist(),
    }
    if not np.allclose(gap_literal, predicted, rtol=1e-12, atol=1e-12):
        return unavailable(ID, STATEMENT, "the kernel disagrees with the hand derivation",
                           **evidence)
    sim = _simulated(SIM_SHIFT)
    evidence["simulation"] = sim
    if np.linalg.norm(gap_literal) <= 1e-12:
        return ClaimVerdict(ID, STATEMENT, HOLDS, None, evidence,
                            summary="eq. 8's desired point is frame-independent")
    sim_note = ""
    if sim.get("available") and "max_final_position_gap" in sim.get("literal", {}):
        sim_note = (f"; simulated: translating the world by {list(SIM_SHIFT)} moves the final "
                    f"positions by {sim['literal']['max_final_position_gap']:.3g} beyond the shift "
                    f"(literal) vs {sim['direction']['max_final_position_gap']:.1e} (direction)")
    evidence["counterexample"] = {
        "what": "the same robot, neighbours, reference and angle in two frames whose origins "
                "differ by b: eq. 8 as printed gives physical desired points alpha2 R(theta) b "
                "apart",
        "gap_norm": float(np.linalg.norm(gap_literal)),
        "rerun": "proofs/claim_eq8_frame_dependence.py (situation and shift in evidence)",
    }
    return ClaimVerdict(
        ID, STATEMENT, REFUTED, None, evidence,
        summary=(f"as printed (rotating the absolute position) the desired point moves by "
                 f"|alpha2 R b| = {np.linalg.norm(gap_literal):.3g} when the origin moves by "
                 f"|b| = {np.linalg.norm(SHIFT):.3g}; the direction reading moves by "
                 f"{np.linalg.norm(gap_direction):.1e}{sim_note}"))


if __name__ == "__main__":
    emit(main())
