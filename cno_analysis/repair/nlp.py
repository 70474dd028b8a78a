"""The repair NLP: the nearest parameter set that satisfies the smooth conditions of ``check``.

Unknowns: z = ln(value) of each free field, the pair spacing r, and the N robot positions P of
one formation equilibrium. Objective: the distance of :mod:`.fields`,
sum_f w_f (z_f - z0_f)^2. Constraints, each from an analysis of the toolkit (names in
:data:`GROUPS`, margins in :class:`Margins`):

- ``order``: l_a > l_r. The pair equilibrium is a stable minimum iff l_a > l_r and
  c_r l_a > c_a l_r (Theorem 1 as derived in ``proofs/theorem1.md``, cno_analysis/pair/);
  with l_r > l_a no stable pair spacing exists, so ``check`` fails whatever the rest.
- ``h_stability``: c_r l_r >= c_a l_a, the H-stability rule for l_r < l_a
  (cno_analysis/formation/scalability.py, ``proofs/scalability.md``); it implies
  c_r l_a > c_a l_r, so with ``order`` the pair equilibrium exists and is stable.
- ``pair``: u'(r) = 0 at r > 0 (the radial gradient of the CasADi pair energy, rescaled by
  e^{r^2/l_a} as in cno_analysis/pair/) and r (1 + m) <= s_d: the pair spacing is sensed.
- ``equilibrium``: P_i = P_d,i of (eq. 10) with a fixed reference point (s_oi = 0), P_d from the
  CasADi Functions ``n_robot_force`` and ``desired_point``: the rest points of the formation.
  The formation may rotate about P_r, so the robot farthest from P_r is pinned to the ray
  y = y_r, x > x_r and its y-equation dropped (the torque identity sum_i Q_i x (Q_i - alpha1 F_i)
  = 0 of central pair forces makes it redundant).
- ``spacing``: |P_i - P_j| >= 2 robot_radius (1 + m) for every pair (``formation.safe_separation``).
- ``cutoff``: no pair within the band of s_d where the force jumps (the coupled-loop
  certificate of cno_analysis/closed_loop/ needs none within 5 %):
  (|d|^2 - a^2)(|d|^2 - b^2) >= 0, a = (0.95 - m) s_d, b = (1.05 + m) s_d.
- ``tracking`` (with ``max_d``): d = W d_unit(k, gamma) <= max_d (1 - m), where the certified
  bound scales as d = (W / gamma) g(k / gamma) (time scaling of the error dynamics,
  ``proofs/tracking.md``): with k / gamma held at the starting ratio, g is the certified value
  there, so the constraint is exact in gamma.
- ``heading_step``: k dt <= 2.785 (1 - m), RK4's stability interval on the heading mode
  dphi' = -k dphi (cno_analysis/scenario/step_stability.py).
- ``formation_step`` (added when a verification reports a step beyond its limit):
  gamma dt lambda_max(alpha1 H) <= 2.785 (1 - m), H the Hessian of Phi, alpha1 H the Jacobian
  of the equilibrium residual, bounded above by Gershgorin's circles (a sufficient condition).

Non-smooth checks (transient collisions of the scenario run, other local minima of the
multi-start search) are not here: :mod:`.search` verifies every solution with ``check`` and
tightens the margins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..closed_loop import RK4_REAL_STABILITY
from ..model import symbolic as sym
from ..params import Params
from .fields import field_value

__all__ = ["GROUPS", "MAX_NLP_ROBOTS", "Margins", "Start", "NlpSolution", "solve_nlp"]

GROUPS = ("order", "h_stability", "pair", "equilibrium", "spacing", "cutoff", "tracking",
          "heading_step", "formation_step", "initial_spacing")

#: Largest swarm whose equilibrium enters the NLP (N^2/2 pair terms); above it the formation
#: constraints are left to the verification by ``check``.
MAX_NLP_ROBOTS = 60
#: Free fields may move by at most this factor either way (keeps IPOPT off absurd scales).
MAX_FACTOR = 1e3
#: IPOPT statuses whose point is accepted (its constraints are re-evaluated all the same).
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: A solution counts as feasible when every constraint holds to this (absolute, in the scaled
#: units of each group).
FEASIBILITY_TOL = 1e-7
#: |ln(new/old)| below this is IPOPT's round-off, not a change (1e-9 relative).
UNMOVED_LOG_TOL = 1e-9
#: The cut-off band of closed_loop.local_certificate_conditions (cno_analysis/formation/
#: equilibrium.py CUTOFF_BAND).
CUTOFF_BAND = 0.05


@dataclass(frozen=True)
class Margins:
    """Relative safety margins of the constraint groups; ``search`` raises them after a failed
    verification."""

    h_stability: float = 1e-4
    order: float = 1e-3
    sensed: float = 0.05
    spacing: float = 0.02
    cutoff: float = 0.01
    step: float = 0.05
    tracking: float = 0.01
    initial_spacing: float = 0.02
    formation_step: bool = False
    #: impose the untruncated H-stability rule (sufficient for the cut-off potential's, see
    #: proofs/scalability.md); off while check's scalability verdict passes without it
    require_h_stability: bool = True

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class Start:
    """One starting point: values of the free fields and positions (N, 2) of the formation."""

    values: dict
    positions: np.ndarray | None
    label: str
    trust: float | None = None   # positions kept within this distance of the start's


@dataclass
class NlpSolution:
    """The best point the starts reached.

    ``feasible`` is True when IPOPT reported success and every constraint holds to
    :data:`FEASIBILITY_TOL`; otherwise ``violations`` names the groups that do not hold, with
    the numbers.
    """

    feasible: bool
    values: dict
    objective: float
    positions: np.ndarray | None
    spacing: float | None
    status: str
    violations: dict = field(default_factory=dict)
    starts: list = field(default_factory=list)
    pair_spacing: float | None = None   # r of the solution (the root of u')


def _pin_index(Q: np.ndarray) -> int:
    return int(np.argmax(np.einsum("ij,ij->i", Q, Q)))


def _rotate_to_pin(Q: np.ndarray) -> tuple[np.ndarray, int]:
    """Rotate positions relative to P_r so that the farthest robot lies on the +x axis."""
    j = _pin_index(Q)
    a = math.atan2(Q[j, 1], Q[j, 0])
    c, s = math.cos(-a), math.sin(-a)
    R = np.array([[c, -s], [s, c]])
    return Q @ R.T, j


class _Problem:
    """The repair NLP as one SX graph (``ca.nlpsol`` with IPOPT) for one base set, free list,
    margins and pinned robot; x = [z (free fields, log), r (pair spacing), vec(P) (2, N)]."""

    def __init__(self, base: Params, free: list[str], weights: dict, margins: Margins,
                 max_d: float | None, d_unit: float | None, pin: int | None,
                 with_formation: bool = True, initial_distance: float | None = None,
                 start_positions=None):
        self.base, self.free, self.margins = base, free, margins
        m = len(free)
        z = ca.SX.sym("z", m)
        r = ca.SX.sym("r")
        self.z0 = np.array([math.log(float(field_value(base, f))) for f in free])
        self.w = np.array([weights[f] for f in free])
        f_obj = ca.sum1(self.w * (z - self.z0) ** 2)
        self.g: list = []
        self.lbg: list = []
        self.ubg: list = []
        self.groups: dict[str, list[tuple[int, int, str]]] = {g: [] for g in GROUPS}
        self.fixed_violations: dict[str, float] = {}
        self._x_syms = [z, r]
        self._z = z

        c_a, l_a = self._val("potential.c_a"), self._val("potential.l_a")
        c_r, l_r = self._val("potential.c_r"), self._val("potential.l_r")
        theta = ca.vertcat(c_a, l_a, c_r, l_r)
        finite_sd = math.isfinite(base.potential.sensing_distance)
        s_d = self._val("potential.sensing_distance") if finite_sd else None
        alpha1 = self._val("formation.alpha1")
        radius = self._val("formation.robot_radius")
        gamma, k = self._val("tracking.gamma"), self._val("tracking.k")
        dt = self._val("scenario.dt")

        self._add_pair_conditions(r, theta, c_a, l_a, s_d)
        self._add_loop_conditions(k, dt, max_d, d_unit, initial_distance)
        n = base.formation.n_robots
        self.n_pos = 0
        xs = [z, r]
        if with_formation and 2 <= n <= MAX_NLP_ROBOTS:
            xs.append(self._add_formation(n, theta, s_d, alpha1, radius, gamma, dt, pin,
                                          start_positions))
        self._build_solver(ca.vertcat(*xs), f_obj, m)

    def _val(self, name):
        """A field's value: exp(z_f) when free, else the base set's number."""
        if name in self.free:
            return ca.exp(self._z[self.free.index(name)])
        return float(field_value(self.base, name))

    def _logval(self, name):
        """A field's logarithm: z_f when free, else that of the base set's number."""
        if name in self.free:
            return self._z[self.free.index(name)]
        return math.log(float(field_value(self.base, name)))

    def _add_pair_conditions(self, r, theta, c_a, l_a, s_d) -> None:
        """``order``, ``h_stability`` and ``pair`` (Theorem 1, the H-stability rule)."""
        mg, logval = self.margins, self._logval
        self._add("order", logval("potential.l_a") - logval("potential.l_r")
                  - math.log1p(mg.order), ">=")
        if mg.require_h_stability:
            self._add("h_stability", logval("potential.c_r") + logval("potential.l_r")
                      - logval("potential.c_a") - logval("potential.l_a")
                      - math.log1p(mg.h_stability), ">=")
        # pair spacing: root of u'(r)/r e^{r^2/l_a} (scale-free), sensed with a margin
        _, du, _ = sym.radial_profile()(r, theta)
        self._add("pair", du / r * ca.exp(ca.fmin(r ** 2 / l_a, 600.0)) * l_a / c_a, "==")
        if s_d is not None:
            self._add("pair", 1 - r * (1 + mg.sensed) / s_d, ">=")

    def _add_loop_conditions(self, k, dt, max_d, d_unit, initial_distance) -> None:
        """``heading_step``, ``tracking`` (eq. 5) and ``initial_spacing``."""
        base, free, mg, logval = self.base, self.free, self.margins, self._logval
        if base.tracking.feedforward == "exact" and ("tracking.k" in free
                                                     or "scenario.dt" in free):
            self._add("heading_step", 1 - k * dt / (RK4_REAL_STABILITY * (1 - mg.step)), ">=")
        if max_d is not None and d_unit is not None:
            # d = (W / gamma) g(k / gamma) with k / gamma held at its starting value
            gamma0 = base.tracking.gamma
            # with both gains free the ratio is held and the bound is exact in gamma; with one
            # free, g(k / gamma) is taken at the start and the verification corrects it
            if "tracking.k" in free and "tracking.gamma" in free:
                self._add("tracking", logval("tracking.k") - logval("tracking.gamma")
                          - math.log(base.tracking.k / gamma0), "==")
            log_d = logval("reference.max_speed") + math.log(d_unit * gamma0) \
                - logval("tracking.gamma")
            self._add("tracking", math.log(max_d * (1 - mg.tracking)) - log_d, ">=")

        if initial_distance is not None and (base.formation.robot_radius > 0
                                             or "formation.robot_radius" in free):
            # the scenario run's first sample: the random start scales with the region
            self._add("initial_spacing", logval("scenario.initial_region")
                      + math.log(initial_distance) - logval("formation.robot_radius")
                      - math.log(2 * (1 + mg.initial_spacing)), ">=")

    def _add_formation(self, n, theta, s_d, alpha1, radius, gamma, dt, pin, start_positions):
        """The positions P and ``equilibrium`` (eq. 10), ``spacing``, ``cutoff`` and
        ``formation_step``; returns vec(P) for the unknowns."""
        base, mg = self.base, self.margins
        P_r = np.asarray(base.reference.position, dtype=float)
        P = ca.SX.sym("P", 2, n)
        vec_p = ca.vec(P)
        self._x_syms.append(ca.vec(P))
        self.n_pos = 2 * n
        s_d_arg = s_d if s_d is not None else 1e300
        F = sym.n_robot_force(n)(P, theta, s_d_arg)
        desired = sym.desired_point()
        G = ca.horzcat(*[P[:, i] - desired(P_r, F[:, i], 0, ca.DM.zeros(2), alpha1,
                                            base.formation.alpha2) for i in range(n)])
        pin = 0 if pin is None else pin
        keep = [G[0, i] for i in range(n)] + [G[1, i] for i in range(n) if i != pin]
        scale = 1.0 / math.sqrt(base.potential.l_r)
        self._add("equilibrium", ca.vertcat(*keep, P[1, pin] - P_r[1]) * scale, "==")
        self._add("equilibrium", P[0, pin] - P_r[0], ">=")
        ii, jj = np.triu_indices(n, 1)
        D = P[:, ii.tolist()] - P[:, jj.tolist()]
        d2 = ca.sum1(D ** 2).T
        if "formation.robot_radius" in self.free or base.formation.robot_radius > 0:
            need2 = (2 * radius * (1 + mg.spacing)) ** 2
            self._add("spacing", d2 / need2 - 1, ">=")
        if s_d is not None:
            # each pair stays on the side of the band it starts nearer to (a disjunction
            # made convex per pair: d^2 <= a^2 inside, d^2 >= b^2 outside)
            a2 = ((1 - CUTOFF_BAND - mg.cutoff) * s_d) ** 2
            b2 = ((1 + CUTOFF_BAND + mg.cutoff) * s_d) ** 2
            P0 = np.asarray(start_positions, dtype=float)
            d0 = np.linalg.norm(P0[ii] - P0[jj], axis=1)
            outside = d0 > base.potential.sensing_distance
            sign = np.where(outside, 1.0, -1.0)
            lim = ca.vertcat(*[b2 if o else a2 for o in outside])
            self._add("cutoff", sign * (d2 - lim) / s_d ** 2, ">=")
        if mg.formation_step:
            J = ca.jacobian(ca.vec(G), ca.vec(P))
            absJ = ca.sqrt(J ** 2 + 1e-18)
            rows = ca.diag(J) + ca.sum2(absJ) - ca.diag(absJ)
            limit = RK4_REAL_STABILITY * (1 - mg.step)
            self._add("formation_step", 1 - rows * gamma * dt / limit, ">=")
        return vec_p

    def _build_solver(self, x, f_obj, m: int) -> None:
        """Bounds on x (each free field within MAX_FACTOR of its start) and the IPOPT solver."""
        self.m = m
        lbx = np.concatenate([self.z0 - math.log(MAX_FACTOR), [1e-6],
                              -np.inf * np.ones(self.n_pos)])
        ubx = np.concatenate([self.z0 + math.log(MAX_FACTOR), [np.inf],
                              np.inf * np.ones(self.n_pos)])
        self.lbx, self.ubx = lbx, ubx
        g = ca.vertcat(*self.g)
        self.g_fun = ca.Function("repair_constraints", [x], [g], ["x"], ["g"])
        self.solver = ca.nlpsol("repair", "ipopt", {"x": x, "f": f_obj, "g": g},
                                {"print_time": False, "error_on_fail": False,
                                 "show_eval_warnings": False,
                                 "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 200,
                                           "tol": 1e-9, "constr_viol_tol": 1e-9,
                                           "mu_strategy": "adaptive"}})

    def _add(self, group: str, expr, sense: str) -> None:
        if not isinstance(expr, ca.SX) or not ca.depends_on(expr, ca.vertcat(*self._x_syms)):
            # a condition on fixed fields only: no unknown can change it, record its violation
            v = np.asarray(ca.DM(ca.evalf(expr)) if isinstance(expr, ca.SX) else expr,
                           dtype=float).ravel()
            worst = float(np.max(np.abs(v))) if sense == "==" else float(np.max(np.maximum(-v, 0)))
            self.fixed_violations[group] = max(self.fixed_violations.get(group, 0.0), worst)
            return
        start = sum(e.numel() for e in self.g)
        n = expr.numel()
        self.g.append(expr)
        if sense == "==":
            self.lbg.append(np.zeros(n))
            self.ubg.append(np.zeros(n))
        else:
            self.lbg.append(np.zeros(n))
            self.ubg.append(np.inf * np.ones(n))
        self.groups[group].append((start, start + n, sense))

    def solve(self, z_init, r_init, positions, trust=None):
        x0 = np.concatenate([z_init, [r_init],
                             (np.asarray(positions).T.ravel(order="F") if self.n_pos else [])])
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        if trust is not None and self.n_pos:
            lbx[self.m + 1:] = x0[self.m + 1:] - trust
            ubx[self.m + 1:] = x0[self.m + 1:] + trust
        res = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate(self.lbg),
                          ubg=np.concatenate(self.ubg))
        x = np.asarray(res["x"], dtype=float).ravel()
        status = self.solver.stats().get("return_status", "?")
        gval = np.asarray(self.g_fun(x), dtype=float).ravel()
        viol = {}
        for name, blocks in self.groups.items():
            if not blocks:
                continue
            worst = 0.0
            for a, b, sense in blocks:
                v = gval[a:b]
                if v.size:
                    worst = max(worst, float(np.max(np.abs(v))) if sense == "==" else
                                float(np.max(np.maximum(-v, 0.0))))
            viol[name] = worst if math.isfinite(worst) else math.inf
        for name, worst in self.fixed_violations.items():
            viol[name] = max(viol.get(name, 0.0), worst)
        z = x[:self.m]
        P = x[self.m + 1:].reshape(-1, 2) if self.n_pos else None
        return z, float(x[self.m]), P, status, viol


def solve_nlp(base: Params, free: list[str], weights: dict, margins: Margins,
              starts: list[Start], *, max_d: float | None = None,
              d_unit: float | None = None, with_formation: bool = True,
              initial_distance: float | None = None) -> NlpSolution:
    """Solve the repair NLP from each start and return the feasible point of least distance
    (else the point of least violation)."""
    n = base.formation.n_robots
    best: NlpSolution | None = None
    records = []
    P_r = np.asarray(base.reference.position, dtype=float)
    formation = with_formation and 2 <= n <= MAX_NLP_ROBOTS
    for start in starts:
        pin, P = None, None
        if formation:
            if start.positions is None:
                raise ValueError("a start without positions for an N-robot problem")
            Q, pin = _rotate_to_pin(np.asarray(start.positions, dtype=float) - P_r)
            P = Q + P_r
        prob = _Problem(base, free, weights, margins, max_d, d_unit, pin, formation,
                        initial_distance, P)
        z_init = np.array([math.log(float(start.values.get(f, field_value(base, f))))
                           for f in free])
        r0 = start.values.get("__r") or math.sqrt(base.potential.l_r)
        z, r, Psol, status, viol = prob.solve(z_init, r0, P, start.trust)
        # a field IPOPT moved by round-off only keeps its exact original value
        z = np.where(np.abs(z - prob.z0) <= UNMOVED_LOG_TOL, prob.z0, z)
        values = {f: (float(field_value(base, f)) if z[i] == prob.z0[i] else
                      float(math.exp(z[i]))) for i, f in enumerate(free)}
        objective = float(np.sum(prob.w * (z - prob.z0) ** 2))
        feasible = status in SOLVED and max(viol.values(), default=0.0) <= FEASIBILITY_TOL
        spacing = None
        if Psol is not None:
            from scipy.spatial.distance import pdist
            spacing = float(np.min(pdist(Psol)))
        cand = NlpSolution(feasible, values, objective, Psol, spacing, status,
                           {g: v for g, v in viol.items() if v > FEASIBILITY_TOL})
        cand.pair_spacing = r
        records.append({"start": start.label, "status": status, "feasible": feasible,
                        "objective": objective, "violations": cand.violations})
        if best is None or _better(cand, best):
            best = cand
    assert best is not None, "solve_nlp needs at least one start"
    best.starts = records
    return best


def _better(a: NlpSolution, b: NlpSolution) -> bool:
    if a.feasible != b.feasible:
        return a.feasible
    if a.feasible:
        return a.objective < b.objective
    return sum(a.violations.values()) < sum(b.violations.values())


def _phi_function(n: int) -> ca.Function:
    """Phi(P; theta, s_d, alpha1, P_r) = sum |P_i - P_r|^2 / (2 alpha1) + interaction energy,
    whose stationary points are the rest points of (eq. 10); built from the model's
    ``n_robot_energy``."""
    P = ca.SX.sym("P", 2, n)
    theta = ca.SX.sym("potential", 4)
    s_d = ca.SX.sym("sensing_distance")
    alpha1 = ca.SX.sym("alpha1")
    P_r = ca.SX.sym("P_r", 2)
    Q = P - ca.repmat(P_r, 1, n)
    phi = ca.sumsqr(Q) / (2 * alpha1) + sym.n_robot_energy(n)(P, theta, s_d)
    return ca.Function("formation_phi", [P, theta, s_d, alpha1, P_r], [phi],
                       ["P", "potential", "sensing_distance", "alpha1", "P_r"], ["phi"])


_RELAX_CACHE: dict = {}


def relax_formation(params: Params, positions: np.ndarray) -> tuple[np.ndarray, bool]:
    """A local minimum of Phi for ``params`` reached from ``positions`` (N, 2) by IPOPT
    (unconstrained): the formation the swarm settles in when the parameters change slowly.
    Returns ``(positions, converged)``."""
    n = params.formation.n_robots
    solver = _RELAX_CACHE.get(n)
    if solver is None:
        x = ca.SX.sym("x", 2 * n)
        p = ca.SX.sym("p", 4 + 1 + 1 + 2)
        phi = _phi_function(n)(ca.reshape(x, 2, n), p[0:4], p[4], p[5], p[6:8])
        solver = ca.nlpsol("relax_formation", "ipopt", {"x": x, "p": p, "f": phi},
                           {"print_time": False, "error_on_fail": False,
                            "show_eval_warnings": False,
                            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 300,
                                      "tol": 1e-10}})
        _RELAX_CACHE[n] = solver
    pot = params.potential
    s_d = pot.sensing_distance if math.isfinite(pot.sensing_distance) else 1e300
    p = np.array([pot.c_a, pot.l_a, pot.c_r, pot.l_r, s_d, params.formation.alpha1,
                  *params.reference.position], dtype=float)
    res = solver(x0=np.asarray(positions, dtype=float).ravel(), p=p)
    ok = solver.stats().get("return_status") in SOLVED
    return np.asarray(res["x"], dtype=float).reshape(n, 2), bool(ok)


def formation_violations(params: Params, positions: np.ndarray, margins: Margins) -> dict:
    """The ``spacing`` and ``cutoff`` groups evaluated at a resting formation of ``params``:
    when both hold, the NLP without the formation already solves the full one (its optimum is
    feasible for the larger problem). ``formation_step`` is reported as unknown (``inf``) when
    the margins ask for it."""
    from scipy.spatial.distance import pdist

    d = pdist(np.asarray(positions, dtype=float))
    out = {}
    need = 2 * params.formation.robot_radius * (1 + margins.spacing)
    if d.size and need > 0 and float(d.min()) < need:
        out["spacing"] = need - float(d.min())
    s_d = params.potential.sensing_distance
    if d.size and math.isfinite(s_d):
        a = (1 - CUTOFF_BAND - margins.cutoff) * s_d
        b = (1 + CUTOFF_BAND + margins.cutoff) * s_d
        inside = (d > a) & (d < b)
        if inside.any():
            out["cutoff"] = int(inside.sum())
    if margins.formation_step:
        out["formation_step"] = math.inf
    return out
