"""The one symbolic model of the paper, as named CasADi Functions.

Every formula of the controller is written here once, as a CasADi SX graph, and wrapped in a
named :class:`casadi.Function` with named inputs and outputs. Everything else in the toolkit
evaluates these Functions (directly, mapped over many robots, or as C code generated from them).

Conventions
-----------
- ``potential`` is the 4-vector ``[c_a, l_a, c_r, l_r]`` (see :func:`potential_vector`).
- ``d = P_i - P_j`` is the relative position of robot i with respect to robot j.
- The pair energy is the potential consistent with (eq. 7)::

      u(r) = c_r exp(-r^2 / l_r) - c_a exp(-r^2 / l_a)

  and the force on i from j is ``f(d) = -grad_d u(|d|)``, which equals the summand of (eq. 7).
  (Eq. 6 as printed has the opposite sign on the repulsive term; :mod:`cno_analysis.audit`
  shows it by differentiating the printed eq. 6.)
- A neighbour is sensed when ``|d| < sensing_distance`` (the cut-off s_d of Sec. 3.1); outside
  it contributes neither energy nor force.
- ``RHO_MIN``: below this distance to the target the bearing atan2 is undefined; the tracking
  law then holds the heading (dphi = 0, dphi_d/dt = 0), so v = 0 and w = 0.
"""

from __future__ import annotations

import functools

import casadi as ca

__all__ = [
    "RHO_MIN",
    "potential_vector",
    "unicycle",
    "pair_potential",
    "pair_potential_eq6_printed",
    "pair_force_eq7_printed",
    "pair_force",
    "radial_profile",
    "sensed",
    "n_robot_force",
    "n_robot_energy",
    "desired_point",
    "tracking_law",
]

#: Distance to the target below which atan2 in (eq. 4) is treated as undefined.
RHO_MIN = 1e-12


def potential_vector(potential) -> list[float]:
    """``[c_a, l_a, c_r, l_r]`` from a :class:`~cno_analysis.params.PotentialParams`."""
    return [potential.c_a, potential.l_a, potential.c_r, potential.l_r]


def _split(theta: ca.SX):
    return theta[0], theta[1], theta[2], theta[3]


def _u_expr(d: ca.SX, theta: ca.SX) -> ca.SX:
    """u(|d|) = c_r exp(-|d|^2/l_r) - c_a exp(-|d|^2/l_a), the potential consistent with (eq. 7)."""
    c_a, l_a, c_r, l_r = _split(theta)
    r2 = ca.dot(d, d)
    return c_r * ca.exp(-r2 / l_r) - c_a * ca.exp(-r2 / l_a)


@functools.cache
def unicycle() -> ca.Function:
    """Unicycle kinematics (eq. 3): q_dot = [v cos(phi), v sin(phi), w]."""
    q = ca.SX.sym("q", 3)
    v = ca.SX.sym("v")
    w = ca.SX.sym("w")
    q_dot = ca.vertcat(v * ca.cos(q[2]), v * ca.sin(q[2]), w)
    return ca.Function("unicycle", [q, v, w], [q_dot], ["q", "v", "w"], ["q_dot"])


@functools.cache
def pair_potential() -> ca.Function:
    """Pair energy u(|d|) consistent with (eq. 7); ``d = P_i - P_j``."""
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    return ca.Function("pair_potential", [d, theta], [_u_expr(d, theta)],
                       ["d", "potential"], ["u"])


@functools.cache
def pair_potential_eq6_printed() -> ca.Function:
    """One summand of (eq. 6) exactly as printed: -(c_a e^{-|d|^2/l_a} + c_r e^{-|d|^2/l_r})."""
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    c_a, l_a, c_r, l_r = _split(theta)
    r2 = ca.dot(d, d)
    u6 = -(c_a * ca.exp(-r2 / l_a) + c_r * ca.exp(-r2 / l_r))
    return ca.Function("pair_potential_eq6_printed", [d, theta], [u6], ["d", "potential"], ["u"])


@functools.cache
def pair_force_eq7_printed() -> ca.Function:
    """One summand of (eq. 7) exactly as printed (the audit's reference, not used for dynamics)."""
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    c_a, l_a, c_r, l_r = _split(theta)
    r2 = ca.dot(d, d)
    f7 = -2 * c_a / l_a * ca.exp(-r2 / l_a) * d + 2 * c_r / l_r * ca.exp(-r2 / l_r) * d
    return ca.Function("pair_force_eq7_printed", [d, theta], [f7], ["d", "potential"], ["f"])


@functools.cache
def pair_force() -> ca.Function:
    """Force on robot i from robot j, ``f = -grad_d u(|d|)`` (eq. 7), and its Jacobian df/dd.

    Outputs ``f`` (2,) and ``jacobian`` (2, 2), symmetric (it is minus the Hessian of u).
    No cut-off is applied here; see :func:`sensed`.
    """
    d = ca.SX.sym("d", 2)
    theta = ca.SX.sym("potential", 4)
    f = -ca.gradient(_u_expr(d, theta), d)
    jac = ca.jacobian(f, d)
    return ca.Function("pair_force", [d, theta], [f, jac], ["d", "potential"], ["f", "jacobian"])


@functools.cache
def radial_profile() -> ca.Function:
    """u(r), u'(r), u''(r) along a ray, by automatic differentiation of the pair energy."""
    r = ca.SX.sym("r")
    theta = ca.SX.sym("potential", 4)
    u = _u_expr(ca.vertcat(r, 0), theta)
    du = ca.gradient(u, r)
    d2u = ca.gradient(du, r)
    return ca.Function("radial_profile", [r, theta], [u, du, d2u],
                       ["r", "potential"], ["u", "du_dr", "d2u_dr2"])


def sensed(d: ca.SX, sensing_distance: ca.SX) -> ca.SX:
    """1 when a neighbour at relative position ``d`` is within the sensing distance, else 0."""
    return ca.dot(d, d) < sensing_distance ** 2


@functools.cache
def n_robot_force(n: int) -> ca.Function:
    """Formation force F_i of (eq. 7) on each of ``n`` robots, with the sensing cut-off.

    Inputs ``P`` (2, n) positions, ``potential`` (4,), ``sensing_distance``; output ``F`` (2, n).
    Built from :func:`pair_force`, so the pair formula is not repeated.
    """
    P = ca.SX.sym("P", 2, n)
    theta = ca.SX.sym("potential", 4)
    s_d = ca.SX.sym("sensing_distance")
    f_pair = pair_force()
    cols = []
    for i in range(n):
        Fi = ca.SX.zeros(2, 1)
        for j in range(n):
            if i != j:
                d = P[:, i] - P[:, j]
                Fi += ca.if_else(sensed(d, s_d), f_pair(d, theta)[0], ca.SX.zeros(2, 1))
        cols.append(Fi)
    F = ca.horzcat(*cols) if cols else ca.SX.zeros(2, 0)
    return ca.Function("n_robot_force", [P, theta, s_d], [F],
                       ["P", "potential", "sensing_distance"], ["F"])


@functools.cache
def n_robot_energy(n: int) -> ca.Function:
    """Interaction energy (1/2) sum_{i != j} u(|P_i - P_j|) over sensed pairs, for ``n`` robots."""
    P = ca.SX.sym("P", 2, n)
    theta = ca.SX.sym("potential", 4)
    s_d = ca.SX.sym("sensing_distance")
    u_pair = pair_potential()
    E = ca.SX(0)
    for i in range(n):
        for j in range(i + 1, n):
            d = P[:, i] - P[:, j]
            E += ca.if_else(sensed(d, s_d), u_pair(d, theta), 0)
    return ca.Function("n_robot_energy", [P, theta, s_d], [E],
                       ["P", "potential", "sensing_distance"], ["energy"])


@functools.cache
def desired_point() -> ca.Function:
    """Desired point of (eq. 10): P_d = P_r + alpha1 F_i + s_oi alpha2 P_oi."""
    P_r = ca.SX.sym("P_r", 2)
    F = ca.SX.sym("F", 2)
    s_o = ca.SX.sym("s_o")
    P_o = ca.SX.sym("P_o", 2)
    alpha1 = ca.SX.sym("alpha1")
    alpha2 = ca.SX.sym("alpha2")
    P_d = P_r + alpha1 * F + s_o * alpha2 * P_o
    return ca.Function("desired_point", [P_r, F, s_o, P_o, alpha1, alpha2], [P_d],
                       ["P_r", "F", "s_o", "P_o", "alpha1", "alpha2"], ["P_d"])


@functools.cache
def tracking_law() -> ca.Function:
    """Tracking law of (eq. 4) with the exact or no feed-forward of d(phi_d)/dt.

    Inputs
        ``q`` (3,) robot state (x, y, phi); ``P_d`` (2,) desired point; ``P_d_dot`` (2,) its
        velocity; ``gains`` (2,) = (k, gamma); ``feedforward`` = 1 (exact) or 0 (none).
    Outputs
        ``v``, ``w`` the commands; ``rho`` = |P_d - P|; ``dphi`` = phi_d - phi wrapped to
        (-pi, pi]; ``phi_d`` = atan2(dy, dx); ``phi_d_dot``, the exact time derivative of phi_d
        along the robot's motion (eq. 3) and the target's, (dx dy' - dy dx') / rho^2.

    For rho < :data:`RHO_MIN` the bearing is undefined: phi_d := phi, phi_d_dot := 0.
    """
    q = ca.SX.sym("q", 3)
    P_d = ca.SX.sym("P_d", 2)
    P_d_dot = ca.SX.sym("P_d_dot", 2)
    gains = ca.SX.sym("gains", 2)
    ff = ca.SX.sym("feedforward")
    k, gamma = gains[0], gains[1]
    phi = q[2]
    dx = P_d[0] - q[0]
    dy = P_d[1] - q[1]
    rho2 = dx * dx + dy * dy
    rho = ca.sqrt(rho2)
    defined = rho > RHO_MIN
    phi_d = ca.if_else(defined, ca.atan2(dy, dx), phi)
    dphi = ca.atan2(ca.sin(phi_d - phi), ca.cos(phi_d - phi))
    v = gamma * rho * ca.cos(dphi)
    # Robot velocity from (eq. 3); relative velocity of the target as seen from the robot.
    ddx = P_d_dot[0] - v * ca.cos(phi)
    ddy = P_d_dot[1] - v * ca.sin(phi)
    safe_rho2 = ca.if_else(defined, rho2, 1)
    phi_d_dot = ca.if_else(defined, (dx * ddy - dy * ddx) / safe_rho2, 0)
    w = k * dphi + ff * phi_d_dot
    return ca.Function(
        "tracking_law",
        [q, P_d, P_d_dot, gains, ff],
        [v, w, rho, dphi, phi_d, phi_d_dot],
        ["q", "P_d", "P_d_dot", "gains", "feedforward"],
        ["v", "w", "rho", "dphi", "phi_d", "phi_d_dot"],
    )
