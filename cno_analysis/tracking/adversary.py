"""Worst tracking error found by simulation: lines, circles of every Omega, adversarial targets.

The integrations here are plain :func:`scipy.integrate.solve_ivp` runs of the CasADi closed
loop (:func:`~cno_analysis.tracking.error_dynamics.closed_loop`), a second method independent of
the simulator in :mod:`cno_analysis.simulate` (which the tests compare against).

The adversary ("hold-angle" family, proofs/tracking.md s. 6) steers the target with |u| = W so
that, without feed-forward, dphi' = kappa (theta* - dphi) (it cancels the robot's heading
dynamics through u_perp and spends the rest of its speed on u_par, pushing rho up). Its
equilibria are exactly the circle steady states; the search is over theta* and kappa.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.optimize import minimize_scalar

from .bounds import circle_steady_state
from .error_dynamics import closed_loop, feedforward_flag

__all__ = [
    "LIMSUP_TAIL",
    "Trajectory",
    "integrate_target",
    "line_target",
    "circle_target",
    "adversarial_run",
    "fast_run",
    "WorstCase",
    "worst_case_search",
    "passthrough_run",
    "PASS_SWITCH_DPHI",
    "simulation_out_of_budget",
    "witness_duration",
    "WITNESS_SETTLE",
]

#: lim sup is estimated as the max over the last LIMSUP_TAIL fraction of a run.
LIMSUP_TAIL = 0.3
_RTOL, _ATOL = 1e-8, 1e-10


@dataclass
class Trajectory:
    """A single-robot run: t (T,), q (T, 3), target (T, 2), target_dot (T, 2), rho, dphi (T,)."""

    t: np.ndarray
    q: np.ndarray
    target: np.ndarray
    target_dot: np.ndarray
    rho: np.ndarray
    dphi: np.ndarray

    def limsup_rho(self, tail: float = LIMSUP_TAIL) -> float:
        return float(np.max(self.rho[self.t >= self.t[-1] * (1 - tail)]))

    def limsup_dphi(self, tail: float = LIMSUP_TAIL) -> float:
        return float(np.max(np.abs(self.dphi[self.t >= self.t[-1] * (1 - tail)])))

    def tail_contraction(self, tail: float = LIMSUP_TAIL) -> float:
        """max rho over the last half of the tail / max over its first half: < 1 while rho is
        still decaying (a lim sup of 0 not yet reached), ~1 at a steady state or a cycle."""
        late = self.t >= self.t[-1] * (1 - tail / 2)
        early = (self.t >= self.t[-1] * (1 - tail)) & ~late
        top = float(np.max(self.rho[early])) if early.any() else 0.0
        return float(np.max(self.rho[late])) / top if top > 0 else 0.0


def _gains(tracking):
    return np.array([tracking.k, tracking.gamma]), feedforward_flag(tracking)


def integrate_target(tracking, target, q0, duration: float, n_out: int = 2001) -> Trajectory:
    """Integrate one robot (eq. 3-4) chasing ``target(t) -> (P (2,), P_dot (2,))``."""
    f = closed_loop()
    gains, ff = _gains(tracking)

    def rhs(t, q):
        P, Pd = target(t)
        return np.asarray(f(q, P, Pd, gains, ff)[0]).ravel()

    ts = np.linspace(0.0, duration, n_out)
    from scipy.integrate import solve_ivp  # lazy: check itself uses only fast_run

    sol = solve_ivp(rhs, (0.0, duration), np.asarray(q0, float), t_eval=ts, rtol=_RTOL,
                    atol=_ATOL, method="DOP853")
    P = np.array([target(t)[0] for t in sol.t])
    Pd = np.array([target(t)[1] for t in sol.t])
    out = [f(sol.y[:, i], P[i], Pd[i], gains, ff) for i in range(sol.t.size)]
    return Trajectory(sol.t, sol.y.T, P, Pd, np.array([float(o[1]) for o in out]),
                      np.array([float(o[2]) for o in out]))


def line_target(V: float, heading: float = 0.0):
    """P(t) = V t (cos h, sin h)."""
    d = np.array([math.cos(heading), math.sin(heading)])
    return lambda t: (V * t * d, V * d)


def circle_target(V: float, omega: float):
    """Circle through the origin's neighbourhood at angular rate omega, speed V (R = V/|omega|)."""
    R = V / abs(omega)
    return lambda t: (R * np.array([math.cos(omega * t), math.sin(omega * t)]),
                      R * omega * np.array([-math.sin(omega * t), math.cos(omega * t)]))


def _adversary_velocity(q, P, tracking, W, theta_star, kappa):
    """Target velocity of the hold-angle adversary in the world frame (|u| = W)."""
    e = P - q[:2]
    rho = float(np.hypot(*e))
    if rho < 1e-12:
        return W * np.array([math.cos(q[2]), math.sin(q[2])])
    eh = e / rho
    ep = np.array([-eh[1], eh[0]])
    bearing = math.atan2(e[1], e[0])
    th = math.atan2(math.sin(bearing - q[2]), math.cos(bearing - q[2]))
    k, g = tracking.k, tracking.gamma
    ff = feedforward_flag(tracking)
    # without feed-forward dphi' = -k th + g s c + u_perp / rho; hold th at theta_star.
    # (With exact feed-forward dphi' = -k th ignores u: the worst target is then the line.)
    u_perp = rho * (k * th - (1 - ff) * g * math.sin(th) * math.cos(th)
                    + kappa * (theta_star - th))
    u_perp = float(np.clip(u_perp, -W, W))
    u_par = math.sqrt(max(W * W - u_perp * u_perp, 0.0))
    return u_par * eh + u_perp * ep


def adversarial_run(tracking, W: float, theta_star: float, kappa: float = 5.0,
                    duration: float = 20.0, q0=(0.0, 0.0, 0.0), P0=(0.1, 0.0),
                    n_out: int = 2001) -> Trajectory:
    """Closed-loop adversary: integrate robot and target together, record the target path."""
    f = closed_loop()
    gains, ff = _gains(tracking)

    def rhs(t, z):
        q, P = z[:3], z[3:]
        u = _adversary_velocity(q, P, tracking, W, theta_star, kappa)
        return np.concatenate([np.asarray(f(q, P, u, gains, ff)[0]).ravel(), u])

    ts = np.linspace(0.0, duration, n_out)
    from scipy.integrate import solve_ivp  # lazy: check itself uses only fast_run

    sol = solve_ivp(rhs, (0.0, duration), np.concatenate([q0, P0]), t_eval=ts, rtol=_RTOL,
                    atol=_ATOL, method="DOP853", dense_output=True)
    z = sol.y.T
    U = np.array([_adversary_velocity(zz[:3], zz[3:], tracking, W, theta_star, kappa)
                  for zz in z])
    out = [f(zz[:3], zz[3:], u, gains, ff) for zz, u in zip(z, U)]
    traj = Trajectory(sol.t, z[:, :3], z[:, 3:], U, np.array([float(o[1]) for o in out]),
                      np.array([float(o[2]) for o in out]))
    traj.dense = sol.sol  # for replaying the target open-loop in the simulator
    traj.velocity = lambda t: _adversary_velocity(sol.sol(t)[:3], sol.sol(t)[3:], tracking,
                                                  W, theta_star, kappa)
    return traj


@functools.cache
def _fast_integrator(kind: str, n_out: int, duration: float) -> ca.Function:
    """CVODES integrator of robot + target, target ``kind`` in {"line", "circle", "adversary"}.

    Parameters ``par`` = (k, gamma, feedforward, W, omega_or_theta_star, kappa). Same closed
    loop (eq. 3-4) as :func:`integrate_target`; the target law is written here in CasADi.
    """
    z = ca.SX.sym("z", 5)
    par = ca.SX.sym("par", 6)
    q, P = z[:3], z[3:]
    gains, ff, W, a1, kappa = par[0:2], par[2], par[3], par[4], par[5]
    if kind == "line":
        u = ca.vertcat(W, 0)
    elif kind == "circle":
        u = a1 * ca.vertcat(-P[1], P[0])
    elif kind == "adversary":
        e = P - q[:2]
        rho = ca.sqrt(ca.dot(e, e))
        eh = e / rho
        ep = ca.vertcat(-eh[1], eh[0])
        th = ca.atan2(ca.sin(ca.atan2(e[1], e[0]) - q[2]), ca.cos(ca.atan2(e[1], e[0]) - q[2]))
        up = rho * (gains[0] * th - (1 - ff) * gains[1] * ca.sin(th) * ca.cos(th)
                    + kappa * (a1 - th))
        up = ca.fmin(ca.fmax(up, -W), W)
        # sqrt(x + eps^2) - eps <= sqrt(x): |u| <= W still, and the Jacobian stays finite
        eps = 1e-9
        u = (ca.sqrt(ca.fmax(W * W - up * up, 0) + eps * eps) - eps) * eh + up * ep
    else:
        raise ValueError(f"`kind` must be line, circle or adversary, got {kind!r}")
    q_dot = closed_loop()(q, P, u, gains, ff)[0]
    grid = list(np.linspace(0.0, duration, n_out)[1:])
    return ca.integrator(f"target_{kind}", "cvodes",
                         {"x": z, "p": par, "ode": ca.vertcat(q_dot, u)}, 0.0, grid,
                         # SUNDIALS' own messages ("At t = ..., mxstep steps taken") off: a
                         # failure is the exception CasADi raises, which the analysis reports
                         {"abstol": _ATOL, "reltol": _RTOL, "max_num_steps": 100000,
                          "disable_internal_warnings": True})


def fast_run(tracking, kind: str, W: float, a1: float, kappa: float = 5.0,
             duration: float = 20.0, q0=(-0.3, 0.1, 0.5), P0=None,
             n_out: int = 801) -> Trajectory:
    """A run of :func:`_fast_integrator`: ``a1`` is Omega (circle) or theta* (adversary)."""
    gains, ff = _gains(tracking)
    if P0 is None:
        P0 = (W / abs(a1), 0.0) if kind == "circle" else (0.0, 0.0)
    z0 = np.concatenate([np.asarray(q0, float), np.asarray(P0, float)])
    par = [gains[0], gains[1], ff, W, a1, kappa]
    Z = np.asarray(_fast_integrator(kind, n_out, float(duration))(x0=z0, p=par)["xf"])
    Z = np.column_stack([z0, Z]).T
    t = np.linspace(0.0, duration, n_out)
    e = Z[:, 3:] - Z[:, :2]
    rho = np.hypot(e[:, 0], e[:, 1])
    bearing = np.arctan2(e[:, 1], e[:, 0])
    dphi = np.arctan2(np.sin(bearing - Z[:, 2]), np.cos(bearing - Z[:, 2]))
    return Trajectory(t, Z[:, :3], Z[:, 3:], np.full_like(Z[:, 3:], np.nan), rho, dphi)


@dataclass
class WorstCase:
    """Largest lim sup rho (and |dphi|) found, with where it was found."""

    limsup_rho: float
    limsup_dphi: float
    where: str
    line: float
    circles: list = field(default_factory=list)       # (Omega, sim lim sup, closed form | None)
    adversary: dict = field(default_factory=dict)
    passthrough: dict = field(default_factory=dict)
    #: of the run that gave ``limsup_rho`` (when it is a single run): its largest rho, and
    #: :meth:`Trajectory.tail_contraction`
    peak_rho: float | None = None
    tail_contraction: float | None = None

    def to_dict(self) -> dict:
        return {"limsup_rho": self.limsup_rho, "limsup_dphi": self.limsup_dphi,
                "where": self.where, "line": self.line, "peak_rho": self.peak_rho,
                "tail_contraction": self.tail_contraction,
                "circles": [{"omega": o, "limsup_rho": r, "closed_form": c}
                            for o, r, c in self.circles],
                "adversary": self.adversary, "passthrough": self.passthrough}


#: The simulated witnesses run at rtol 1e-8: beyond these gains the runs are too stiff
#: (steps ~ max(k, gamma) t) for check's budget, or the fast and slow time scales too far apart.
SIM_MAX_GAIN = 200.0
SIM_MAX_RATIO = 1e3
#: A witness lasts this many slowest time constants 1 / min(k, gamma), so its tail is steady,
WITNESS_SETTLE = 20.0
#: and at least this many time units.
WITNESS_MIN_DURATION = 20.0


#: The hold-angle search (about 40 runs) locates theta* on runs of at most this many fast time
#: constants 1 / max(k, gamma) (and at least WITNESS_MIN_DURATION), a slow loop's long witness
#: costing seconds a run; the runs it reports (theta*, and near pi) take the full duration.
SEARCH_TIME_CONSTANTS = 100.0


def witness_duration(tracking) -> float:
    """How long each simulated witness runs (see :data:`WITNESS_SETTLE`)."""
    return max(WITNESS_MIN_DURATION, WITNESS_SETTLE / min(tracking.k, tracking.gamma))


def simulation_out_of_budget(tracking) -> str | None:
    """Why the worst-case search is not run for these gains (None when it is)."""
    k, g = tracking.k, tracking.gamma
    if max(k, g) > SIM_MAX_GAIN:
        return (f"max(k, gamma) = {max(k, g):.3g} > {SIM_MAX_GAIN:g}: the closed loop is too "
                "stiff to simulate within check's budget")
    if max(k / g, g / k) > SIM_MAX_RATIO:
        return (f"k / gamma = {k / g:.3g} is outside [1/{SIM_MAX_RATIO:g}, {SIM_MAX_RATIO:g}]: "
                "the fast and slow time scales cannot both be simulated within check's budget")
    return None


def _passthrough_witness(tracking, W: float) -> dict:
    """The pursuit-and-pass-through run of :func:`worst_case_search` at speed ``W`` > 0, or
    ``{"skipped": why}`` when one cycle is too stiff for check's budget."""
    t_cycle = ((math.log(math.pi / PASS_SWITCH_DPHI) + 3.0) / tracking.k
               + 3.0 / tracking.gamma)
    stiffness = t_cycle * max(tracking.k, tracking.gamma)
    if stiffness <= PASS_MAX_TIME_CONSTANTS:
        # exact feed-forward, one cycle: the start (dphi = 0, target ahead) makes the first
        # pass restart dphi at pi exactly, and every later cycle repeats that turn; without
        # feed-forward the restart angle drifts, so the second cycle is the estimate
        return passthrough_run(tracking, W, cycles=1 if feedforward_flag(tracking) else 2)
    return {"skipped": f"one cycle lasts {stiffness:.3g} time constants "
                       f"(> {PASS_MAX_TIME_CONSTANTS}): k / gamma = "
                       f"{tracking.k / tracking.gamma:.3g} is too extreme to simulate "
                       "in check's budget"}


def worst_case_search(tracking, W: float, *, n_circles: int = 8, duration: float | None = None,
                      search: bool = True) -> WorstCase:
    """Worst lim sup rho over a line at speed W, circles at speed W for Omega across
    (0, 1.2 k pi], the hold-angle adversary (theta* searched on (0, pi)) and the
    pursuit-and-pass-through adversary (:func:`passthrough_run`); each run lasts ``duration``
    (default :func:`witness_duration`).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> wc = worst_case_search(DEFAULT.tracking, 1.0, n_circles=2, search=False)
    >>> round(wc.line, 4)                  # V / gamma
    0.2
    """
    ff = bool(feedforward_flag(tracking))
    k = tracking.k
    duration = witness_duration(tracking) if duration is None else duration
    best = (-1.0, 0.0, "")
    runs = {}   # where -> its trajectory
    lt = fast_run(tracking, "line", W, 0.0, duration=duration)
    line = lt.limsup_rho()
    best = max(best, (line, lt.limsup_dphi(), "line"))
    runs["line"] = lt
    circles = []
    for om in np.linspace(0.15, 1.2, n_circles) * k * math.pi:
        tr = fast_run(tracking, "circle", W, float(om), duration=duration)
        cf = circle_steady_state(W, om, k, tracking.gamma, ff)
        circles.append((float(om), tr.limsup_rho(), cf.rho))
        best = max(best, (tr.limsup_rho(), tr.limsup_dphi(), f"circle Omega = {om:.4g}"))
        runs[f"circle Omega = {om:.4g}"] = tr
    adv: dict = {}
    if search and ff:
        # with exact feed-forward dphi' = -k dphi whatever the target does, so no target holds
        # an angle: the hold-angle family reduces to lines; the pass-through below is the
        # worst case (proofs/tracking.md s. 2)
        adv = {"skipped": "exact feed-forward: dphi' = -k dphi ignores the target, so the "
                          "hold-angle family cannot hold an angle"}
    elif search:
        short = min(duration, max(WITNESS_MIN_DURATION,
                                  SEARCH_TIME_CONSTANTS / max(tracking.k, tracking.gamma)))

        def neg(th):
            return -fast_run(tracking, "adversary", W, th, duration=short).limsup_rho()
        grid = np.linspace(0.2, 2.8, 14)
        vals = [neg(th) for th in grid]
        i = int(np.argmin(vals))
        res = minimize_scalar(neg, bounds=(grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]),
                              method="bounded", options={"xatol": 1e-4, "maxiter": 25})
        th = float(res.x) if res.fun < vals[i] else float(grid[i])
        run = fast_run(tracking, "adversary", W, th, duration=duration)  # the full duration
        adv = {"theta_star": th, "limsup_rho": run.limsup_rho(),
               "limsup_dphi": run.limsup_dphi()}
        best = max(best, (run.limsup_rho(), run.limsup_dphi(),
                          f"hold-angle adversary theta* = {th:.4g}"))
        runs[f"hold-angle adversary theta* = {th:.4g}"] = run
        far = fast_run(tracking, "adversary", W, 3.0, duration=duration)
        adv["held_dphi_near_pi"] = far.limsup_dphi()
        best = (best[0], max(best[1], far.limsup_dphi()), best[2])
    passing = _passthrough_witness(tracking, W) if W > 0 else {}
    if passing and "skipped" not in passing:
        best = max(best, (passing["limsup_rho"], passing["limsup_dphi"],
                          "pursuit-and-pass-through adversary"))
        best = (best[0], max(best[1], passing["limsup_dphi"]), best[2])
    worst = runs.get(best[2])
    return WorstCase(limsup_rho=best[0], limsup_dphi=best[1], where=best[2], line=line,
                     circles=circles, adversary=adv, passthrough=passing,
                     peak_rho=float(np.max(worst.rho)) if worst is not None else None,
                     tail_contraction=worst.tail_contraction() if worst is not None else None)


# ----------------------------------------------------------------------------- pass-through


#: The pass-through adversary switches from fleeing to charging once |dphi| < this (the next
#: pass then restarts dphi at pi - this, within 1e-4 of the worst restart).
PASS_SWITCH_DPHI = 1e-4
#: ... and is not run when one cycle spans more time constants max(k, gamma) t than this
#: (about 1e4 integrator steps at rtol 1e-9): extreme gain ratios; the search says so.
PASS_MAX_TIME_CONSTANTS = 2000.0


def passthrough_run(tracking, W: float, *, cycles: int = 3, q0=(0.0, 0.0, 0.0),
                    P0=(0.5, 0.0)) -> dict:
    """The pursuit-and-pass-through adversary on the full closed loop (eq. 3-4), |u| = W.

    Each cycle: *charge* (u = -W e, straight at the robot) until rho < 1e-6 W / gamma; *pass*
    (the target continues through the robot: its position is mirrored through the robot,
    so dphi jumps by pi, as a target moving on through P does); *flee* (u = +W e, radially
    away) while the robot turns, until |dphi| < :data:`PASS_SWITCH_DPHI` (or a time long enough
    for that with exact feed-forward). The target always moves along the bearing line, so u_perp = 0 and the exact
    feed-forward stays finite. Returns {"limsup_rho": the largest rho over the flee phases
    after the first pass, "peaks": rho peak per cycle, "limsup_dphi": largest |dphi| after a
    pass}.
    """
    from scipy.integrate import solve_ivp

    f = closed_loop()
    gains, ff = _gains(tracking)
    eps = 1e-6 * max(W, 1e-12) / tracking.gamma   # well above the step error, so never skipped
    # long enough for dphi = pi e^{-k t} to reach PASS_SWITCH_DPHI, and for rho to settle
    t_flee = (math.log(math.pi / PASS_SWITCH_DPHI) + 3.0) / tracking.k + 3.0 / tracking.gamma

    def make_rhs(sign):
        def rhs(t, z):
            q, P = z[:3], z[3:]
            e = P - q[:2]
            r = math.hypot(e[0], e[1])
            u = sign * W * e / r if r > 0 else np.zeros(2)
            return np.concatenate([np.asarray(f(q, P, u, gains, ff)[0]).ravel(), u])
        return rhs

    def rho_of(z):
        return math.hypot(z[3] - z[0], z[4] - z[1])

    def dphi_of(z):
        b = math.atan2(z[4] - z[1], z[3] - z[0])
        return math.atan2(math.sin(b - z[2]), math.cos(b - z[2]))

    def arrive(t, z):
        return rho_of(z) - eps
    arrive.terminal, arrive.direction = True, -1

    def aligned(t, z):
        return abs(dphi_of(z)) - PASS_SWITCH_DPHI
    aligned.terminal, aligned.direction = True, -1

    z = np.concatenate([np.asarray(q0, float), np.asarray(P0, float)])
    peaks, dphis = [], []
    opts = dict(rtol=1e-9, atol=1e-12, method="DOP853")
    if W <= 0:
        return {"limsup_rho": 0.0, "peaks": [], "limsup_dphi": 0.0}
    for _ in range(cycles):
        sol = solve_ivp(make_rhs(-1.0), (0.0, 10.0 * rho_of(z) / W + 1.0), z, events=arrive,
                        **opts)
        if sol.status != 1:     # rho' <= -W while charging: reaching rho = 0 is guaranteed
            raise RuntimeError(f"pass-through adversary: the charge did not reach the robot "
                               f"({sol.message})")
        z = sol.y[:, -1].copy()
        z[3:] = 2 * z[:2] - z[3:]            # the target continues through the robot
        dphis.append(abs(dphi_of(z)))
        sol = solve_ivp(make_rhs(1.0), (0.0, t_flee), z, events=aligned, dense_output=True,
                        **opts)
        ts = np.linspace(sol.t[0], sol.t[-1], 4001)
        Z = sol.sol(ts)
        peaks.append(float(np.max(np.hypot(Z[3] - Z[0], Z[4] - Z[1]))))
        z = sol.y[:, -1].copy()
    return {"limsup_rho": max(peaks[1:] or peaks), "peaks": peaks,
            "limsup_dphi": max(dphis[1:] or dphis)}


# ----------------------------------------------------------------------------- periodic search


def periodic_run(tracking, W: float, psis, period: float, *, cycles: int = 6,
                 q0=(0.0, 0.0, 0.0), P0=(0.3, 0.0)) -> float:
    """lim sup rho (max over the last half of ``cycles``) on the full closed loop (eq. 3-4)
    under a time-periodic bang-bang target: for period / len(psis) at a time it holds the
    direction ``psis[j]`` relative to the bearing, u = W (cos psi e + s(rho) sin psi e_perp).

    s(rho) = min(1, rho / rho_s), rho_s = 0.05 W / gamma, turns the sideways part off near the
    robot (still |u| <= W): there u_perp / rho would make the loop too stiff to integrate, and
    the target passes straight through instead (its position mirrored through the robot, as in
    :func:`passthrough_run`), keeping its world direction (psi + pi relative to the flipped
    bearing) for the rest of the segment. -inf when an integration fails.
    """
    from scipy.integrate import solve_ivp

    f = closed_loop()
    gains, ff = _gains(tracking)
    eps = 1e-6 * max(W, 1e-12) / tracking.gamma
    rho_s = 0.05 * W / tracking.gamma

    def rhs(t, z, psi):
        e = z[3:] - z[:2]
        r = math.hypot(e[0], e[1])
        if r <= 0:
            return np.zeros(5)
        eh = e / r
        ep = np.array([-eh[1], eh[0]])
        u = W * (math.cos(psi) * eh + min(1.0, r / rho_s) * math.sin(psi) * ep)
        return np.concatenate([np.asarray(f(z[:3], z[3:], u, gains, ff)[0]).ravel(), u])

    def arrive(t, z, psi):
        return math.hypot(z[3] - z[0], z[4] - z[1]) - eps
    arrive.terminal, arrive.direction = True, -1

    z = np.concatenate([np.asarray(q0, float), np.asarray(P0, float)])
    seg = period / len(psis)
    worst = -math.inf
    for cyc in range(cycles):
        for psi in psis:
            t0 = 0.0
            passes = 0
            while t0 < seg:
                sol = solve_ivp(rhs, (t0, seg), z, args=(float(psi),), events=arrive,
                                rtol=1e-8, atol=1e-11, method="DOP853")
                if not sol.success:
                    return -math.inf
                z = sol.y[:, -1].copy()
                if cyc >= cycles // 2:
                    worst = max(worst, float(np.max(np.hypot(sol.y[3] - sol.y[0],
                                                             sol.y[4] - sol.y[1]))))
                t0 = sol.t[-1]
                if sol.status == 1:
                    # the target passes through the robot and keeps its world direction for
                    # the rest of the segment: relative to the flipped bearing that is psi + pi
                    z[3:] = 2 * z[:2] - z[3:]
                    psi = psi + math.pi
                    passes += 1
                    if passes > 100:           # a Zeno-like chatter: give up on this strategy
                        return -math.inf
    return worst


def optimise_periodic(tracking, W: float, *, segments: int = 3, starts: int = 2,
                      max_evals: int = 30, seed: int = 0) -> dict:
    """A numerical optimiser over periodic bang-bang target strategies (:func:`periodic_run`):
    Nelder-Mead on (psi_1..psi_m, log period) from ``starts`` random starts, maximising the
    simulated lim sup rho. Returns {"limsup_rho", "psis", "period", "evaluations"}."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    base = 1.0 / min(tracking.k, tracking.gamma)
    best = {"limsup_rho": -math.inf, "psis": None, "period": None}
    count = [0]

    def period_of(x):
        return base * math.exp(float(np.clip(x, -2.0, 2.0)))

    def neg(x):
        count[0] += 1
        v = periodic_run(tracking, W, x[:-1], period_of(x[-1]))
        return -v if math.isfinite(v) else 1e9

    for _ in range(starts):
        x0 = np.concatenate([rng.uniform(-math.pi, math.pi, segments), [rng.uniform(-1, 1)]])
        res = minimize(neg, x0, method="Nelder-Mead", options={"maxfev": max_evals})
        if -res.fun > best["limsup_rho"]:
            best = {"limsup_rho": float(-res.fun), "psis": [float(v) for v in res.x[:-1]],
                    "period": period_of(res.x[-1])}
    best["evaluations"] = count[0]
    return best
