"""Two evaluations of the same closed-loop right-hand side: compiled C and CasADi's VM.

Both follow the same sequence (driver.c documents it): pass 1 sums the pair force (eq. 7) over
the pairs closer than s_d, found afresh at every evaluation (compiled: sorted strips in C;
CasADi: a k-d tree); stage A gives P_d (eq. 10) and each robot's velocity (eq. 3, 4); pass 2
sums dF_i/dt = sum_j J(P_i - P_j)(Pdot_i - Pdot_j); stage C applies (eq. 4) with the exact
feed-forward and (eq. 3). The compiled path folds stages A and C into one evaluation of
``stage_lin`` (w is affine in the rates; see :func:`kernels.stage_lin`), the CasADi backend
applies ``stage_a`` and ``stage_c`` as written, so their agreement also checks that split.
In leader mode robot 0 tracks the reference with F_0 = 0 and the others take P_0, Pdot_0 as
their P_r, P_r_dot.

``CompiledBackend`` calls the C library of :mod:`cno_analysis.simulate.compiled`;
``CasadiBackend`` evaluates the same Functions mapped over pairs and robots (slow, compiler-free),
and is the tests' cross-check of the compiled path.

``par`` is the float vector of driver.c: [c_a, l_a, c_r, l_r, s_d^2, alpha1, alpha2, k, gamma,
feedforward, v_max, w_max, literal, leader].
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ..errors import SimulationError
from . import kernels
from . import tolerances as tol
from .neighbours import nearest_within, pairs_within

__all__ = ["CompiledBackend", "CasadiBackend", "make_par"]


def make_par(params) -> np.ndarray:
    """The ``par`` vector of driver.c from a :class:`~cno_analysis.params.Params`."""
    p, tr, fo = params.potential, params.tracking, params.formation
    return np.array([p.c_a, p.l_a, p.c_r, p.l_r, p.sensing_distance * p.sensing_distance, fo.alpha1, fo.alpha2,
                     tr.k, tr.gamma, 1.0 if tr.feedforward == "exact" else 0.0, tr.v_max,
                     tr.w_max, 1.0 if params.obstacle_avoidance.mode == "literal" else 0.0,
                     1.0 if params.leader.enabled else 0.0], dtype=float)


def _flag_error(code: int) -> SimulationError:
    if code == 51:
        return SimulationError("out of memory for the neighbour rows of the simulator "
                               "(too many sensed pairs)")
    where = {1: "pair force", 2: "stage A", 3: "stage C", 4: "unicycle"}.get(code // 10, "?")
    return SimulationError(f"a generated CasADi kernel ({where}) returned error flag {code % 10}")


class CompiledBackend:
    """The closed loop through the compiled C library.

    Parameters
    ----------
    par : ndarray
        :func:`make_par`.
    n : int
        Number of robots.
    threads : int
        OpenMP threads (the result does not depend on it).
    cell : float, optional
        Strip height and search radius of the neighbour search, at least the sensing distance
        (default: it); the loop
        passes max(s_d, 2 robot_radius), the distance below which ``near2`` is exact.
    collide : float, optional
        List, with every ``near2``, the pairs closer than this (at most ``cell``; the loop
        passes 2 robot_radius): :meth:`collisions`. Default: none listed.
    """

    name = "compiled"

    def __init__(self, par: np.ndarray, n: int, threads: int = 1, cell: float | None = None,
                 collide: float | None = None):
        from . import compiled
        self.lib = compiled.load()
        self.threads = int(threads)
        self.lib.set_threads(self.threads)
        self.par = np.ascontiguousarray(par, dtype=float)
        self.n = n
        self.cell = float(np.sqrt(self.par[4]) if cell is None else cell)
        if not self.cell * self.cell >= self.par[4]:   # par[4] = s_d^2 (inf past 1e154)
            raise ValueError(f"cell {self.cell} is smaller than the sensing distance")
        self._ctx = self.lib.ctx_new(n, self.cell, tol.ROW_JACOBIAN_BUDGET_BYTES)
        if not self._ctx:
            raise SimulationError(f"out of memory for the simulator's work arrays ({n} robots)")
        self._free = self.lib.ctx_free
        self.collide = collide
        if collide is not None:
            if not 0.0 <= collide <= self.cell:
                raise ValueError(f"collide {collide} is outside [0, cell = {self.cell}]")
            self.lib.ctx_set_collide(self._ctx, float(collide))
        self.out = np.zeros((n, 4))
        self.Pd = np.zeros((n, 2))
        self.near2 = np.zeros(n)

    def __del__(self):
        ctx, self._ctx = getattr(self, "_ctx", None), None
        if ctx:
            self._free(ctx)

    def collisions(self) -> np.ndarray | None:
        """Keys i n + j (i < j, sorted, int64) of the pairs closer than ``collide`` at the
        state of the last call that returned ``near2`` (``rhs``, or ``rk4``'s start); None
        when no ``collide`` was given."""
        if self.collide is None:
            return None
        m = int(self.lib.ctx_collisions(self._ctx, None))
        keys = np.empty(m, dtype=np.int64)
        if m:
            self.lib.ctx_collisions(self._ctx, keys.ctypes.data)
        keys.sort()
        return keys

    @property
    def builds(self) -> int:
        """Neighbour-search builds so far (one per evaluation of the right-hand side)."""
        return int(self.lib.ctx_builds(self._ctx))

    @property
    def directed_pairs(self) -> int:
        """Sensed (robot, neighbour) entries at the last step's first stage (2 x pairs)."""
        return int(self.lib.ctx_pairs(self._ctx))

    def _set_threads(self):
        # another backend in this process may have changed the OpenMP thread count
        self.lib.set_threads(self.threads)

    def rhs(self, q, ref, so, rot):
        """(q_dot (N,3), out (N,4) = v, w, rho, dphi, P_d (N,2), near2 (N,)) at state q;
        near2 is each robot's smallest squared distance to another below cell^2, else inf."""
        self._set_threads()
        qdot = np.zeros((self.n, 3))
        out = np.zeros((self.n, 4))
        Pd = np.zeros((self.n, 2))
        near2 = np.zeros(self.n)
        code = self.lib.rhs(self._ctx, np.ascontiguousarray(q, dtype=float),
                            np.ascontiguousarray(ref, dtype=float), so, rot, self.par, qdot,
                            out, Pd, near2)
        if code:
            raise _flag_error(code)
        return qdot, out, Pd, near2

    def rk4(self, q0, dt, ref3, so, rot):
        """One RK4 step; returns (q1, out, P_d, near2) with the stage-1 outputs (buffers reused
        by the next call)."""
        self._set_threads()
        q1 = np.empty((self.n, 3))
        code = self.lib.rk4(self._ctx, np.ascontiguousarray(q0, dtype=float), dt,
                            np.ascontiguousarray(ref3, dtype=float), so, rot, self.par, q1,
                            self.out, self.Pd, self.near2)
        if code:
            raise _flag_error(code)
        return q1, self.out, self.Pd, self.near2

    def hold_rk4(self, q0, dt, vw):
        """One RK4 step of (eq. 3) with held commands ``vw`` (N, 2)."""
        self._set_threads()
        q1 = np.empty((self.n, 3))
        qs = np.empty((self.n, 3))
        k = np.empty(12 * self.n)
        code = self.lib.hold_rk4(self.n, np.ascontiguousarray(q0, dtype=float), dt,
                                 np.ascontiguousarray(vw), qs, k, q1)
        if code:
            raise _flag_error(code)
        return q1


@functools.lru_cache(maxsize=32)
def _mapped(name: str, m: int) -> ca.Function:
    return kernels.CASADI_KERNELS[name]().map(m, "serial")


class CasadiBackend:
    """The same closed loop, with the kernels evaluated by CasADi (mapped Functions); the
    neighbour pairs come from a k-d tree at every evaluation (:mod:`.neighbours`)."""

    name = "casadi"

    def __init__(self, par: np.ndarray, n: int, threads: int = 1, cell: float | None = None,
                 collide: float | None = None):
        self.par = np.asarray(par, dtype=float)
        self.n = n
        self.cell = float(np.sqrt(self.par[4]) if cell is None else cell)
        self.builds = 0

    def collisions(self) -> None:
        """None: this backend does not list collisions (the metrics search them)."""
        return None

    def _forces(self, P):
        par = self.par
        pi, pj = pairs_within(P, float(np.sqrt(par[4])))
        self.builds += 1
        d = P[pi] - P[pj]
        F = np.zeros((self.n, 2))
        J = np.zeros((0, 2, 2))
        if pi.size:
            M = pi.size
            f, jac = _mapped("pair_force", M)(d.T, np.tile(par[:4, None], (1, M)))
            f = np.asarray(f).T
            J = np.asarray(jac).reshape(2, M, 2).transpose(1, 0, 2)
            np.add.at(F, pi, f)
            np.add.at(F, pj, -f)
        return F, J, pi, pj

    def rhs(self, q, ref, so, rot):
        """(q_dot (N,3), out (N,4) = v, w, rho, dphi, P_d (N,2), near2 (N,))."""
        par, n = self.par, self.n
        q = np.asarray(q, dtype=float)
        ref = np.asarray(ref, dtype=float)
        leader = par[13] != 0.0
        P = q[:, :2]
        F, J, pi, pj = self._forces(P)
        if leader:
            F[0] = 0.0
        Pr = np.tile(ref[:2], (n, 1))
        if leader:
            Pr[1:] = P[0]
        lit, alpha, gains, vmax = par[12], par[5:7], par[7:9], par[10]
        Pd, _v, Pdot = _mapped("stage_a", n)(q.T, Pr.T, F.T, so[None, :], rot.T, lit,
                                                  alpha, gains, vmax)
        Pd = np.asarray(Pd).T
        Pdot = np.asarray(Pdot).T
        Prdot = np.tile(ref[2:4], (n, 1))
        if leader:
            Prdot[1:] = Pdot[0]
        dF = np.zeros((n, 2))
        if J.shape[0]:
            u = Pdot[pi] - Pdot[pj]
            t = np.einsum("pab,pb->pa", J, u)
            np.add.at(dF, pi, t)
            np.add.at(dF, pj, -t)
        if leader:
            dF[0] = 0.0
        res = _mapped("stage_c", n)(q.T, Pr.T, Prdot.T, F.T, dF.T, so[None, :], rot.T,
                                         lit, alpha, gains, par[9], vmax, par[11], Pdot.T)
        qdot = np.asarray(res[0]).T
        out = np.column_stack([np.asarray(x).ravel() for x in res[1:5]])
        return qdot, out, Pd, nearest_within(P, self.cell)

    def rk4(self, q0, dt, ref3, so, rot):
        """One RK4 step; returns (q1, out, P_d, near2) with the stage-1 outputs."""
        k1, out, Pd, near2 = self.rhs(q0, ref3[0], so, rot)
        k2 = self.rhs(q0 + 0.5 * dt * k1, ref3[1], so, rot)[0]
        k3 = self.rhs(q0 + 0.5 * dt * k2, ref3[1], so, rot)[0]
        k4 = self.rhs(q0 + dt * k3, ref3[2], so, rot)[0]
        return q0 + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), out, Pd, near2

    def hold_rk4(self, q0, dt, vw):
        """One RK4 step of (eq. 3) with held commands ``vw`` (N, 2)."""
        f = _mapped("unicycle", self.n)

        def rhs(q):
            return np.asarray(f(q.T, vw[None, :, 0], vw[None, :, 1])).T
        k1 = rhs(q0)
        k2 = rhs(q0 + 0.5 * dt * k1)
        k3 = rhs(q0 + 0.5 * dt * k2)
        k4 = rhs(q0 + dt * k3)
        return q0 + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
