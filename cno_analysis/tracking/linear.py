"""Linearisation of the tracking loop (eq. 3-4) about its steady motions.

The state is the error seen from a frame turning with the target at rate Omega (Omega = 0: a
straight line): z = (e_x, e_y, phi_rel), e = P_d - P in that frame and phi_rel the heading in
it. With the robot placed at the origin and the target moving at u_t (constant in the frame),

    e' = u_t - (robot velocity of eq. 3) - Omega S e,      phi_rel' = w - Omega,

with (v, w) from the law (eq. 4). Every formula is the CasADi model's: the plant is
``unicycle``, the law ``tracking_law``; only the frame change is written here. The steady motion
(trailing a line, chasing a circle) is found by a Newton solve started from the closed forms of
:mod:`cno_analysis.tracking.bounds`, and A_cl = A_p + B_p K is linearised at it.

Sampled data (``tracking.sample_period`` = h > 0): (v, w) are computed from the sampled state
and held. At the steady motion the inputs are constant, so it is also a steady motion of the
sampled loop, and its linearisation is the zero-order-hold discretisation of (A_p, B_p) closed
by K: x+ = (Phi + Gamma K) x. :func:`max_stable_sample_period` finds the largest h with
spectral radius < 1 (grid, then bisection).

python-control: every loop is available as a ``control.StateSpace`` (:attr:`LinearisedLoop.sys`)
for the user's own analysis, and python-control's ``damp`` and ``c2d`` are the independent
cross-check of the numbers computed here (tests/test_tracking_linear.py). The numbers themselves come from numpy/scipy.linalg (eigenvalues, the
ZOH by the augmented matrix exponential), so that ``check`` need not import python-control,
whose import (scipy.signal, matplotlib.pyplot) costs about 0.7 s of a cold check.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import expm
from scipy.optimize import fsolve

from ..model import symbolic as sym
from .bounds import circle_steady_state, line_steady_error
from .error_dynamics import feedforward_flag

__all__ = [
    "EQUILIBRIUM_ATOL",
    "LinearisedLoop",
    "relative_model",
    "linearise",
    "sampled_closed_loop",
    "max_stable_sample_period",
]

#: The Newton-refined steady motion must zero the rates to this (rates are O(1)).
EQUILIBRIUM_ATOL = 1e-10


@functools.cache
def relative_model() -> ca.Function:
    """Plant and law in the turning frame: inputs z (3,), vw (2,), u_t (2,), omega, gains, ff;
    outputs ``z_dot`` (plant, inputs vw), ``law`` (2,) the commands of (eq. 4) at z,
    ``rho``, ``dphi``."""
    z = ca.SX.sym("z", 3)
    vw = ca.SX.sym("vw", 2)
    ut = ca.SX.sym("u_t", 2)
    om = ca.SX.sym("omega")
    gains = ca.SX.sym("gains", 2)
    ff = ca.SX.sym("feedforward")
    q = ca.vertcat(0, 0, z[2])
    q_dot = sym.unicycle()(q, vw[0], vw[1])
    e = z[0:2]
    Se = ca.vertcat(-e[1], e[0])
    z_dot = ca.vertcat(ut - q_dot[0:2] - om * Se, q_dot[2] - om)
    # The law sees the inertial frame that coincides with the turning one at this instant: the
    # target velocity there is u_t (-Omega S e is only the frame's rotation of e, not motion).
    out = sym.tracking_law()(q=q, P_d=e, P_d_dot=ut, gains=gains, feedforward=ff)
    return ca.Function("relative_model", [z, vw, ut, om, gains, ff],
                       [z_dot, ca.vertcat(out["v"], out["w"]), out["rho"], out["dphi"]],
                       ["z", "vw", "u_t", "omega", "gains", "feedforward"],
                       ["z_dot", "law", "rho", "dphi"])


@functools.cache
def _jacobians() -> ca.Function:
    z = ca.SX.sym("z", 3)
    vw = ca.SX.sym("vw", 2)
    ut = ca.SX.sym("u_t", 2)
    om = ca.SX.sym("omega")
    gains = ca.SX.sym("gains", 2)
    ff = ca.SX.sym("feedforward")
    z_dot, law, rho, dphi = relative_model()(z, vw, ut, om, gains, ff)
    return ca.Function("relative_jacobians", [z, vw, ut, om, gains, ff],
                       [ca.jacobian(z_dot, z), ca.jacobian(z_dot, vw), ca.jacobian(law, z),
                        ca.jacobian(z_dot, ut) + ca.mtimes(ca.jacobian(z_dot, vw),
                                                           ca.jacobian(law, ut)),
                        ca.jacobian(rho, z), ca.jacobian(dphi, z)],
                       ["z", "vw", "u_t", "omega", "gains", "feedforward"],
                       ["A_p", "B_p", "K", "B_u", "C_rho", "C_dphi"])


@dataclass
class LinearisedLoop:
    """Linearisation about a steady motion.

    Attributes
    ----------
    kind : str
        ``"line"`` or ``"circle"``.
    z_star : ndarray (3,)
        Steady state; ``rho_star``, ``dphi_star`` its error; ``residual`` |z'| there.
    A_p, B_p, K : ndarray
        Plant (inputs v, w) and law gain; ``A`` = A_p + B_p K the closed loop.
    B_u : ndarray (3, 2)
        Input matrix of a target-velocity perturbation (through the plant and the law).
    C_rho, C_dphi : ndarray (1, 3)
        Output rows of rho and dphi.
    sys : control.StateSpace
        (A, B_u, [C_rho; C_dphi], 0), built on first access (imports python-control).
    eigenvalues, natural_frequency, damping : ndarray
        Eigenvalues of A, |lambda| and -Re(lambda)/|lambda| (python-control's ``damp``).
    stable : bool
        All Re(eigenvalues) < 0.
    """

    kind: str
    V: float
    omega: float
    z_star: np.ndarray
    rho_star: float
    dphi_star: float
    residual: float
    A_p: np.ndarray
    B_p: np.ndarray
    K: np.ndarray
    A: np.ndarray
    B_u: np.ndarray
    C_rho: np.ndarray
    C_dphi: np.ndarray
    eigenvalues: np.ndarray
    natural_frequency: np.ndarray
    damping: np.ndarray
    stable: bool

    @functools.cached_property
    def sys(self):
        """The closed loop as a ``control.StateSpace`` (A, B_u, [C_rho; C_dphi], 0)."""
        import control

        return control.ss(self.A, self.B_u, np.vstack([self.C_rho, self.C_dphi]),
                          np.zeros((2, 2)))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "V": self.V, "omega": self.omega, "rho": self.rho_star,
                "dphi": self.dphi_star, "stable": self.stable,
                "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
                "damping": [float(x) for x in self.damping]}


def linearise(tracking, V: float, omega: float = 0.0) -> LinearisedLoop:
    """Linearise about trailing a line (omega = 0) or chasing a circle at rate omega, speed V.

    Raises
    ------
    ValueError
        No steady motion exists (no feed-forward and |omega| >= k pi), or the Newton solve does
        not reach :data:`EQUILIBRIUM_ATOL`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> lin = linearise(DEFAULT.tracking, 1.0)
    >>> round(lin.rho_star, 12), lin.stable
    (0.2, True)
    """
    k, g = tracking.k, tracking.gamma
    ff = feedforward_flag(tracking)
    gains = [k, g]
    if omega == 0.0:
        kind = "line"
        ut = np.array([V, 0.0])
        rho, th = line_steady_error(V, g), 0.0
        alpha = 0.0
    else:
        kind = "circle"
        ss = circle_steady_state(V, omega, k, g, bool(ff))
        if not ss.exists:
            raise ValueError(ss.message)
        rho, th = ss.rho, ss.dphi
        ut = np.array([0.0, V * math.copysign(1.0, omega)])
        c, s = math.cos(th), math.sin(th)
        # angle from e to u_t: cos = gamma rho c^2 / V, sin = rho (Omega - ff-term) / V
        alpha = math.atan2(rho * (omega - (1 - ff) * g * s * c), g * rho * c * c)
    bearing = math.atan2(ut[1], ut[0]) - alpha
    z0 = np.array([rho * math.cos(bearing), rho * math.sin(bearing), bearing - th])
    f = relative_model()

    def rates(z):
        law = f(z, [0.0, 0.0], ut, omega, gains, ff)[1]
        return np.asarray(f(z, law, ut, omega, gains, ff)[0]).ravel()

    with warnings.catch_warnings():
        # "not making good progress": the residual below decides, and says why
        warnings.simplefilter("ignore", RuntimeWarning)
        z_star = fsolve(rates, z0, xtol=1e-14)
    res = float(np.max(np.abs(rates(z_star))))
    if res > EQUILIBRIUM_ATOL:
        raise ValueError(f"steady motion not found: |z'| = {res:.3g} > {EQUILIBRIUM_ATOL:g}")
    law = f(z_star, [0.0, 0.0], ut, omega, gains, ff)[1]
    J = _jacobians()(z_star, law, ut, omega, gains, ff)
    A_p, B_p, K, B_u, C_r, C_d = (np.asarray(x, dtype=float) for x in J)
    A = A_p + B_p @ K
    out = f(z_star, law, ut, omega, gains, ff)
    poles = np.linalg.eigvals(A)
    wn = np.abs(poles)
    # a pole at 0 has no damping ratio (python-control gives nan too)
    zeta = np.divide(-poles.real, wn, out=np.full(wn.shape, np.nan), where=wn > 0)
    return LinearisedLoop(kind, V, omega, z_star, float(out[2]), float(out[3]), res, A_p, B_p,
                          K, A, B_u, C_r, C_d, poles, wn, zeta,
                          bool(np.all(np.real(poles) < 0)))


def _zoh(A_p: np.ndarray, B_p: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of the zero-order hold: expm([[A, B], [0, 0]] h) = [[Phi, Gamma], [0, I]]."""
    n, m = B_p.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A_p, B_p
    E = expm(M * period)
    return E[:n, :n], E[:n, n:]


def sampled_closed_loop(lin: LinearisedLoop, period: float) -> np.ndarray:
    """Phi + Gamma K: the ZOH discretisation of (A_p, B_p) at ``period``, closed by K."""
    Phi, Gamma = _zoh(lin.A_p, lin.B_p, period)
    return Phi + Gamma @ lin.K


def _radius(lin, h):
    return float(np.max(np.abs(np.linalg.eigvals(sampled_closed_loop(lin, h)))))


def max_stable_sample_period(lin: LinearisedLoop, h_max: float = 10.0,
                             rtol: float = 1e-6) -> float | None:
    """Largest h such that every period in (0, h] keeps the ZOH loop stable (spectral radius
    < 1), by a geometric grid from 1e-4 and bisection; ``None`` if even 1e-4 is unstable."""
    grid = np.geomspace(1e-4, h_max, 40)
    ok = [_radius(lin, h) < 1.0 for h in grid]
    if not ok[0]:
        return None
    if all(ok):
        return float(h_max)
    i = ok.index(False)
    lo, hi = grid[i - 1], grid[i]
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if _radius(lin, mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return float(lo)
