"""Tracking error dynamics of (eq. 3-4) in the world and robot frames, from the CasADi model.

The polar form (rho', dphi'), its closed forms and the polynomial data of the certificates live
in :mod:`cno_analysis.model.polar` (re-exported here); this module adds the robot-frame error
e_r = R(-phi)(P_d - P) (x_r' = u_1 - v + w y_r, y_r' = u_2 - w x_r, proofs/tracking.md s. 1)
and the world-frame closed loop of one robot used by the independent solve_ivp cross-checks.
"""

from __future__ import annotations

import functools

import casadi as ca

from ..model import symbolic as sym
from ..model.polar import (POLY_FIT_ATOL, POLY_VARS, PolarPolynomials,  # noqa: F401 - re-exported
                           _rates_of_law_outputs, feedforward_flag, polar_error_dynamics,
                           polar_polynomial_data, polar_rates, split_rho, trig_monomials)

__all__ = [
    "POLY_FIT_ATOL",
    "POLY_VARS",
    "polar_error_dynamics",
    "robot_frame_error_dynamics",
    "closed_loop",
    "polar_rates",
    "PolarPolynomials",
    "polar_polynomial_data",
    "feedforward_flag",
]


@functools.cache
def robot_frame_error_dynamics() -> ca.Function:
    """Rates of the error e_r = R(-phi) (P_d - P) in the robot frame, from (eq. 3-4).

    Inputs ``e`` (2,) = (x_r, y_r), ``u_robot`` (2,) the target velocity in the robot frame,
    ``gains``, ``feedforward``, ``phi``. Output ``e_dot`` (2,). (Closed form in
    ``proofs/tracking.md``: x_r' = u_1 - v + w y_r, y_r' = u_2 - w x_r.)
    """
    e = ca.SX.sym("e", 2)
    ur = ca.SX.sym("u_robot", 2)
    gains = ca.SX.sym("gains", 2)
    ff = ca.SX.sym("feedforward")
    phi = ca.SX.sym("phi")
    R = ca.vertcat(ca.horzcat(ca.cos(phi), -ca.sin(phi)), ca.horzcat(ca.sin(phi), ca.cos(phi)))
    q = ca.vertcat(0, 0, phi)
    P_d = ca.mtimes(R, e)
    u = ca.mtimes(R, ur)
    law = sym.tracking_law()
    out = law(q=q, P_d=P_d, P_d_dot=u, gains=gains, feedforward=ff)
    q_dot = sym.unicycle()(q, out["v"], out["w"])
    # e_r = R(-phi)(P_d - P) as a function of (q, P_d); differentiate along (q_dot, u).
    z = ca.SX.sym("z", 5)
    Rz = ca.vertcat(ca.horzcat(ca.cos(z[2]), ca.sin(z[2])),
                    ca.horzcat(-ca.sin(z[2]), ca.cos(z[2])))
    er = ca.mtimes(Rz, z[3:5] - z[0:2])
    jac = ca.Function("robot_frame_jacobian", [z], [ca.jacobian(er, z)])
    e_dot = ca.mtimes(jac(ca.vertcat(q, P_d)), ca.vertcat(q_dot, u))
    return ca.Function("robot_frame_error_dynamics", [e, ur, gains, ff, phi], [e_dot],
                       ["e", "u_robot", "gains", "feedforward", "phi"], ["e_dot"])


@functools.cache
def closed_loop() -> ca.Function:
    """World-frame closed loop of one robot: q_dot from (eq. 3) with the law (eq. 4).

    Inputs ``q`` (3,), ``P_d`` (2,), ``P_d_dot`` (2,), ``gains``, ``feedforward``; outputs
    ``q_dot`` (3,), ``rho``, ``dphi``. Used by the independent solve_ivp cross-checks.
    """
    q = ca.SX.sym("q", 3)
    P_d = ca.SX.sym("P_d", 2)
    P_d_dot = ca.SX.sym("P_d_dot", 2)
    gains = ca.SX.sym("gains", 2)
    ff = ca.SX.sym("feedforward")
    out = sym.tracking_law()(q=q, P_d=P_d, P_d_dot=P_d_dot, gains=gains, feedforward=ff)
    q_dot = sym.unicycle()(q, out["v"], out["w"])
    return ca.Function("closed_loop", [q, P_d, P_d_dot, gains, ff],
                       [q_dot, out["rho"], out["dphi"]],
                       ["q", "P_d", "P_d_dot", "gains", "feedforward"],
                       ["q_dot", "rho", "dphi"])


