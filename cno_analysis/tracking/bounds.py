"""Closed-form ultimate bounds and steady errors of the tracking loop (eq. 4, 5).

These are the independent references (derived in ``proofs/tracking.md``) against which the
linearisation, the LMI, the SOS certificate and the simulations are tested.

- Exact feed-forward, |dP_d/dt| <= W, *if no target passes through the robot*: dphi(t) =
  dphi(0) e^{-kt}, so lim |dphi| = 0 and lim sup rho <= W / gamma (a line attains it).
  A target can always force rho = 0 (run at the robot) and pass through; dphi then restarts at
  pi and the worst case over all targets is :func:`passthrough_worst_case` (> W / gamma when
  k / gamma is below about 2), with delta = pi.
- Line at speed V: the robot trails at rho = V / gamma, dphi = 0 (both variants).
- Circle of angular rate Omega, target speed V = R |Omega|:
  exact feed-forward: rho = V / sqrt(gamma^2 + Omega^2), dphi = 0;
  no feed-forward: dphi = Omega / k and
  rho = V / sqrt((Omega - gamma s c)^2 + gamma^2 c^4), s = sin(Omega/k), c = cos(Omega/k),
  which exists only for |Omega| < k pi (w = k dphi cannot reach Omega otherwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

__all__ = [
    "exact_feedforward_bound",
    "line_steady_error",
    "CircleSteadyState",
    "circle_steady_state",
    "worst_circle",
    "passthrough_worst_case",
]


def exact_feedforward_bound(W: float, gamma: float) -> tuple[float, float]:
    """(d, delta) = (W / gamma, 0) for exact feed-forward **assuming no target passes through
    the robot** (proofs/tracking.md, s. 2; for every target see :func:`passthrough_worst_case`).

    Examples
    --------
    >>> exact_feedforward_bound(1.0, 5.0)
    (0.2, 0.0)
    """
    return W / gamma, 0.0


def line_steady_error(V: float, gamma: float) -> float:
    """rho of the robot trailing a target on a straight line at speed V: V / gamma."""
    return V / gamma


@dataclass(frozen=True)
class CircleSteadyState:
    """Relative equilibrium of the robot chasing a target on a circle.

    ``exists`` False (with ``message``) when |Omega| >= k pi without feed-forward.
    """

    exists: bool
    rho: float | None
    dphi: float | None
    message: str


def circle_steady_state(V: float, omega: float, k: float, gamma: float,
                        feedforward: bool) -> CircleSteadyState:
    """Closed-form steady (rho, dphi) for a circle at angular rate ``omega`` and speed ``V``.

    Examples
    --------
    >>> s = circle_steady_state(1.0, 0.0, 5.0, 5.0, True)
    >>> s.rho, s.dphi
    (0.2, 0.0)
    """
    if feedforward:
        return CircleSteadyState(True, V / math.hypot(gamma, omega), 0.0, "dphi = 0")
    th = omega / k
    if abs(th) >= math.pi:
        return CircleSteadyState(False, None, None,
                                 f"|Omega| = {abs(omega):.4g} >= k pi = {k * math.pi:.4g}: the "
                                 "heading rate k dphi cannot match Omega, no steady state")
    s, c = math.sin(th), math.cos(th)
    den = math.sqrt((omega - gamma * s * c) ** 2 + gamma ** 2 * c ** 4)
    return CircleSteadyState(True, V / den, th, "dphi = Omega / k")


def worst_circle(W: float, k: float, gamma: float, feedforward: bool) -> tuple[float, float]:
    """Largest steady rho over every circle at speed W: returns (rho, Omega).

    With feed-forward it is Omega = 0 (the line), W / gamma. Without, the maximum of
    :func:`circle_steady_state` over 0 <= Omega < k pi (grid, then bounded refinement).
    """
    if feedforward:
        return W / gamma, 0.0
    grid = np.linspace(0.0, k * math.pi * (1 - 1e-9), 4001)
    vals = np.array([circle_steady_state(W, om, k, gamma, False).rho for om in grid])
    i = int(np.argmax(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if hi > lo:
        res = minimize_scalar(lambda om: -circle_steady_state(W, om, k, gamma, False).rho,
                              bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
        if -res.fun > vals[i]:
            return float(-res.fun), float(res.x)
    return float(vals[i]), float(grid[i])


#: Right-hand side evaluations allowed to the pass-through integration (1-2 s here; k / gamma =
#: 2e-21 finishes in 0.5 s, below ~1e-22 LSODA's steps shrink without end).
PASSTHROUGH_MAX_EVALUATIONS = 200_000


class _TooStiff(Exception):
    pass


def passthrough_worst_case(k: float, gamma: float, W: float = 1.0, n: int = 4001
                           ) -> tuple[float, np.ndarray, np.ndarray]:
    """lim sup rho over every target with |u| <= W, exact feed-forward (proofs/tracking.md
    s. 2): an independent reference for the certificate, computed without any Lyapunov
    function.

    The target passes through the robot (rho = 0, dphi restarts at pi), then flees with
    u_par = W while the heading turns, dphi = pi e^{-k t}; rho solves
    d rho / d dphi = (W - gamma rho cos^2 dphi) / (-k dphi) from rho(pi) = 0. Starting the
    turn anywhere else gives a smaller rho at every later dphi (comparison of solutions of the
    same scalar ODE), and the pursuer can repeat the pass every cycle, so
    lim sup rho = max(max over the turn, W / gamma) (the last term: a line).
    Returns (that lim sup, the dphi grid, rho on it).

    Examples
    --------
    >>> round(passthrough_worst_case(5.0, 5.0)[0], 4)      # 1.2674 W / gamma
    0.2535
    """
    from scipy.integrate import solve_ivp

    # in units of W / gamma the problem depends on r = k / gamma only; stiff for small r
    # (LSODA with the exact Jacobian; DOP853 stalls there)
    r = k / gamma
    calls = [0]

    def rhs(th, y):
        # LSODA's steps shrink without end when r is below ~1e-22 (k = 1e-25 did not finish
        # in 120 s): a cap on the work, so the analysis ends inconclusive instead of hanging
        calls[0] += 1
        if calls[0] > PASSTHROUGH_MAX_EVALUATIONS:
            raise _TooStiff
        return [(1.0 - y[0] * math.cos(th) ** 2) / (-r * th)]

    def jac(th, y):
        return [[math.cos(th) ** 2 / (r * th)]]

    stop = 1e-6
    ths = np.linspace(math.pi, stop, n)
    try:
        # k / gamma near the float range's end overflows the slope: LSODA then fails, said below
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            sol = solve_ivp(rhs, (math.pi, stop), [0.0], t_eval=ths, rtol=1e-11, atol=1e-14,
                            method="LSODA", jac=jac)
    except _TooStiff:
        raise RuntimeError(
            f"pass-through envelope integration did not finish within "
            f"{PASSTHROUGH_MAX_EVALUATIONS} evaluations (k / gamma = {r:.3g}: too stiff; the "
            "worst case grows without bound as k / gamma -> 0, 7.6e11 W / gamma at 2e-21)"
        ) from None
    if not sol.success:
        raise RuntimeError(f"pass-through envelope integration failed: {sol.message}")
    rho = sol.y[0] * (W / gamma)
    return max(float(np.max(rho)), W / gamma), sol.t, rho
