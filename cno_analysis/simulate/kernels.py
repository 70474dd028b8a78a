"""The simulator's per-robot and per-pair kernels, composed from the one CasADi model.

No formula of the paper is typed here: the kernels call the named Functions of
:mod:`cno_analysis.model.symbolic` (``unicycle`` (eq. 3), ``tracking_law`` (eq. 4),
``pair_force`` (eq. 7), ``desired_point`` (eq. 10)) and add only glue: the obstacle offset of
(eq. 8) in its two readings, saturation, and the time derivative of P_d by forward-mode
automatic differentiation.

Per-robot kernels (one robot, all inputs dense column vectors); the compiled path uses
:func:`stage_lin`, the CasADi backend ``stage_a`` and ``stage_c``:

``stage_a(q, P_r, F, s_o, rot_o, literal, alpha, gains, v_max) -> (P_d, v, P_dot)``
    Desired point (eq. 10) and the robot's velocity from (eq. 3) with v from (eq. 4), clipped to
    ``|v| <= v_max``. ``v`` does not depend on the feed-forward, so there is no algebraic loop.
``stage_c(q, P_r, P_r_dot, F, F_dot, s_o, rot_o, literal, alpha, gains, feedforward,
v_max, w_max, P_dot) -> (q_dot, v, w, rho, dphi, P_d, P_d_dot)``
    dP_d/dt = J_{P_r} P_r_dot + J_F F_dot + J_{P_i} P_dot (forward AD of the P_d expression),
    then (eq. 4) with that P_d_dot, saturation, then (eq. 3).

Obstacle offset P_oi (eq. 8) with R(theta) = [[cos, sin], [-sin, cos]] as printed, from the
input ``rot_o`` = (cos theta_oi, sin theta_oi):

- ``literal = 1``: P_oi = R(theta) (x_i, y_i), the absolute position, as eq. 8 is printed.
- ``literal = 0`` ("direction", the text's meaning): P_oi = R(theta) (P_r + alpha1 F_i - P_i),
  the vector from the robot toward its obstacle-free desired point, rotated. Then
  P_d - P_i = (I + alpha2 R(theta)) (P_r + alpha1 F_i - P_i): the direction of travel is turned
  by a random angle while the robot meets the obstacle, and nothing else changes.
"""

from __future__ import annotations

import functools

import casadi as ca

from ..model import symbolic as sym

__all__ = ["obstacle_offset", "stage_a", "stage_c", "stage_lin", "pair_force", "unicycle",
           "KERNELS"]


def _offset_expr(P, P_r, F, rot_o, literal, alpha1):
    """P_oi of (eq. 8): R(theta) applied to P (literal) or to P_r + alpha1 F - P (direction).

    ``rot_o`` = (cos theta_oi, sin theta_oi); the loop evaluates them once per encounter."""
    c, s = rot_o[0], rot_o[1]
    rot = ca.vertcat(ca.horzcat(c, s), ca.horzcat(-s, c))
    base = ca.if_else(literal, P, P_r + alpha1 * F - P)
    return ca.mtimes(rot, base)


@functools.cache
def obstacle_offset() -> ca.Function:
    """P_oi of (eq. 8) as a named Function (``literal`` = 1: eq. 8 as printed; 0: direction)."""
    P = ca.SX.sym("P", 2)
    P_r = ca.SX.sym("P_r", 2)
    F = ca.SX.sym("F", 2)
    rot_o = ca.SX.sym("rot_o", 2)
    literal = ca.SX.sym("literal")
    alpha1 = ca.SX.sym("alpha1")
    return ca.Function("obstacle_offset", [P, P_r, F, rot_o, literal, alpha1],
                       [_offset_expr(P, P_r, F, rot_o, literal, alpha1)],
                       ["P", "P_r", "F", "rot_o", "literal", "alpha1"], ["P_o"])


def _clip(x, bound):
    return ca.fmin(ca.fmax(x, -bound), bound)


def _desired(q, P_r, F, s_o, rot_o, literal, alpha):
    P = q[0:2]
    P_o = obstacle_offset()(P, P_r, F, rot_o, literal, alpha[0])
    return sym.desired_point()(P_r, F, s_o, P_o, alpha[0], alpha[1])


def _syms():
    return dict(
        q=ca.SX.sym("q", 3), P_r=ca.SX.sym("P_r", 2), P_r_dot=ca.SX.sym("P_r_dot", 2),
        F=ca.SX.sym("F", 2), F_dot=ca.SX.sym("F_dot", 2), s_o=ca.SX.sym("s_o"),
        rot_o=ca.SX.sym("rot_o", 2), literal=ca.SX.sym("literal"), alpha=ca.SX.sym("alpha", 2),
        gains=ca.SX.sym("gains", 2), feedforward=ca.SX.sym("feedforward"),
        v_max=ca.SX.sym("v_max"), w_max=ca.SX.sym("w_max"), P_dot=ca.SX.sym("P_dot", 2),
    )


STAGE_A_INPUTS = ("q", "P_r", "F", "s_o", "rot_o", "literal", "alpha", "gains", "v_max")
STAGE_C_INPUTS = ("q", "P_r", "P_r_dot", "F", "F_dot", "s_o", "rot_o", "literal", "alpha",
                  "gains", "feedforward", "v_max", "w_max", "P_dot")


@functools.cache
def stage_a() -> ca.Function:
    """Desired point (eq. 10) and robot velocity (eq. 3, 4); see the module docstring."""
    x = _syms()
    P_d = _desired(x["q"], x["P_r"], x["F"], x["s_o"], x["rot_o"], x["literal"], x["alpha"])
    zero2 = ca.SX.zeros(2, 1)
    v = sym.tracking_law()(x["q"], P_d, zero2, x["gains"], 0)[0]
    v = _clip(v, x["v_max"])
    P_dot = sym.unicycle()(x["q"], v, 0)[0:2]
    return ca.Function("stage_a", [x[n] for n in STAGE_A_INPUTS], [P_d, v, P_dot],
                       list(STAGE_A_INPUTS), ["P_d", "v", "P_dot"])


@functools.cache
def stage_c() -> ca.Function:
    """Exact dP_d/dt, tracking law (eq. 4) with feed-forward, saturation and (eq. 3)."""
    x = _syms()
    q = x["q"]
    P_d = _desired(q, x["P_r"], x["F"], x["s_o"], x["rot_o"], x["literal"], x["alpha"])
    args = ca.vertcat(x["P_r"], x["F"], q[0:2])
    rates = ca.vertcat(x["P_r_dot"], x["F_dot"], x["P_dot"])
    P_d_dot = ca.jtimes(P_d, args, rates)
    v, w, rho, dphi, _phi_d, _phi_d_dot = sym.tracking_law()(q, P_d, P_d_dot, x["gains"],
                                                             x["feedforward"])
    v = _clip(v, x["v_max"])
    w = _clip(w, x["w_max"])
    q_dot = sym.unicycle()(q, v, w)
    return ca.Function("stage_c", [x[n] for n in STAGE_C_INPUTS],
                       [q_dot, v, w, rho, dphi, P_d, P_d_dot], list(STAGE_C_INPUTS),
                       ["q_dot", "v", "w", "rho", "dphi", "P_d", "P_d_dot"])


STAGE_LIN_INPUTS = ("q", "P_r", "F", "s_o", "rot_o", "literal", "alpha", "gains", "feedforward",
                    "v_max")
STAGE_LIN_OUTPUTS = ("P_d", "P_dot", "w0", "dw_drates", "q_dot0", "dq_dot_dw", "rho", "dphi",
                     "v")


@functools.cache
def stage_lin() -> ca.Function:
    """Everything of the tracking law (eq. 4) that the compiled path needs, in one evaluation.

    The feed-forward makes w depend on the neighbours' velocities through F_dot, which are
    known only after every robot's v. But w is *affine* in the rates r = (P_r_dot, F_dot):
    dphi_d/dt is linear in dP_d/dt (eq. 4), and dP_d/dt is linear in r (it is a Jacobian-vector
    product). So this kernel returns w0 = w(r = 0) and the exact gradient dw/dr (CasADi AD),
    and the second pass only forms w = w0 + (dw/dr) r; likewise q_dot = q_dot0 + (dq_dot/dw) w
    (eq. 3 is linear in w). Saturation of w is applied after. This evaluates the model's
    Functions once per robot and stage instead of twice; the tests check it against
    :func:`stage_c`, which applies the law directly.

    Outputs: ``P_d`` (2), ``P_dot`` (2), ``w0``, ``dw_drates`` (1x4, over P_r_dot then F_dot),
    ``q_dot0`` (3), ``dq_dot_dw`` (3), ``rho``, ``dphi``, ``v`` (saturated).
    """
    x = _syms()
    q = x["q"]
    P_d = _desired(q, x["P_r"], x["F"], x["s_o"], x["rot_o"], x["literal"], x["alpha"])
    zero2 = ca.SX.zeros(2, 1)
    v = _clip(sym.tracking_law()(q, P_d, zero2, x["gains"], 0)[0], x["v_max"])
    P_dot = sym.unicycle()(q, v, 0)[0:2]
    rates = ca.vertcat(x["P_r_dot"], x["F_dot"])
    args = ca.vertcat(x["P_r"], x["F"], q[0:2])
    P_d_dot = ca.jtimes(P_d, args, ca.vertcat(rates, P_dot))
    _v, w, rho, dphi, _phi_d, _phi_d_dot = sym.tracking_law()(q, P_d, P_d_dot, x["gains"],
                                                              x["feedforward"])
    zero4 = ca.SX.zeros(4, 1)
    w0 = ca.substitute(w, rates, zero4)
    dw = ca.substitute(ca.jacobian(w, rates), rates, zero4)
    w_sym = ca.SX.sym("w")
    q_dot_w = sym.unicycle()(q, v, w_sym)
    q_dot0 = ca.substitute(q_dot_w, w_sym, 0)
    dq_dw = ca.substitute(ca.jacobian(q_dot_w, w_sym), w_sym, 0)
    outs = [ca.densify(e) for e in (P_d, P_dot, w0, dw, q_dot0, dq_dw, rho, dphi, v)]
    return ca.Function("stage_lin", [x[n] for n in STAGE_LIN_INPUTS], outs,
                       list(STAGE_LIN_INPUTS), list(STAGE_LIN_OUTPUTS))


def pair_force() -> ca.Function:
    """The model's pair force and Jacobian (eq. 7), unchanged."""
    return sym.pair_force()


def unicycle() -> ca.Function:
    """The model's unicycle kinematics (eq. 3), unchanged (used under zero-order hold)."""
    return sym.unicycle()


#: The Functions compiled to C, under the C names the driver calls.
KERNELS = {"cno_pair_force": pair_force, "cno_stage_lin": stage_lin, "cno_unicycle": unicycle}

#: The Functions the CasADi backend maps over pairs and robots (it applies the tracking law
#: directly, with stage_a and stage_c, and so also checks stage_lin's affine split).
CASADI_KERNELS = {"pair_force": pair_force, "stage_a": stage_a, "stage_c": stage_c,
                  "unicycle": unicycle}
