"""Two evaluations of the same closed-loop right-hand side: compiled C and CasADi's VM.

Both follow the same sequence (driver.c documents it): pass 1 sums the pair force (eq. 7) over
the sensed listed pairs; stage A gives P_d (eq. 10) and each robot's velocity (eq. 3, 4); pass 2
sums dF_i/dt = sum_j J(P_i - P_j)(Pdot_i - Pdot_j); stage C applies (eq. 4) with the exact
feed-forward and (eq. 3). The compiled path folds stages A and C into one evaluation of
``stage_lin`` (w is affine in the rates; see :func:`kernels.stage_lin`), the CasADi backend
applies ``stage_a`` and ``stage_c`` as written, so their agreement also checks that split. In leader mode robot 0 tracks the reference with F_0 = 0 and the
others take P_0, Pdot_0 as their P_r, P_r_dot.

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

__all__ = ["CompiledBackend", "CasadiBackend", "make_par", "LIST_EXPIRED"]

#: Return code of an RK4 step refused because the neighbour list expired.
LIST_EXPIRED = 1


def make_par(params) -> np.ndarray:
    """The ``par`` vector of driver.c from a :class:`~cno_analysis.params.Params`."""
    p, tr, fo = params.potential, params.tracking, params.formation
    return np.array([p.c_a, p.l_a, p.c_r, p.l_r, p.sensing_distance ** 2, fo.alpha1, fo.alpha2,
                     tr.k, tr.gamma, 1.0 if tr.feedforward == "exact" else 0.0, tr.v_max,
                     tr.w_max, 1.0 if params.obstacle_avoidance.mode == "literal" else 0.0,
                     1.0 if params.leader.enabled else 0.0], dtype=float)


def _flag_error(code: int) -> SimulationError:
    where = {1: "pair force", 2: "stage A", 3: "stage C", 4: "unicycle"}.get(code // 10, "?")
    return SimulationError(f"a generated CasADi kernel ({where}) returned error flag {code % 10}")


class CompiledBackend:
    """The closed loop through the compiled C library."""

    name = "compiled"

    def __init__(self, par: np.ndarray, n: int, threads: int = 1):
        from . import compiled
        self.lib = compiled.load()
        self.threads = int(threads)
        self.lib.set_threads(self.threads)
        self.near2 = np.zeros(n)
        self.par = np.ascontiguousarray(par, dtype=float)
        self.n = n
        self._np = -1
        self.qs = np.zeros((n, 3))
        self.k = np.zeros(4 * 3 * n)
        self.out = np.zeros((n, 4))
        self.Pd = np.zeros((n, 2))

    def _ensure(self, npairs: int) -> None:
        if npairs != self._np:
            self.wk = np.zeros(max(1, self.lib.workspace_size(self.n, npairs)))
            self.r2 = np.zeros(max(1, npairs))
            self.k = np.zeros(4 * 3 * self.n)
            self._np = npairs

    def _csr(self, nl):
        # every per-robot sum gathers along the CSR rows
        return nl.rowptr, nl.csr_pair, nl.csr_other, nl.csr_sign

    def rhs(self, q, ref, so, rot, nl):
        """(q_dot (N,3), out (N,4) = v, w, rho, dphi, P_d (N,2), r2 (npairs,), near2 (N,))
        at state q; near2 is each robot's smallest squared distance over the listed pairs."""
        self._ensure(nl.npairs)
        qdot = np.zeros((self.n, 3))
        out = np.zeros((self.n, 4))
        Pd = np.zeros((self.n, 2))
        near2 = np.zeros(self.n)
        code = self.lib.rhs(self.n, nl.npairs, nl.pi, nl.pj, *self._csr(nl),
                            np.ascontiguousarray(q), np.ascontiguousarray(ref, dtype=float), so,
                            rot, self.par, self.wk, qdot, out, Pd, self.r2, near2)
        if code:
            raise _flag_error(code)
        return qdot, out, Pd, self.r2[:nl.npairs].copy(), near2

    def rk4(self, q0, dt, ref3, so, rot, nl):
        """One RK4 step; returns (code, q1, out, P_d, r2, near2) with the stage-1 outputs."""
        self._ensure(nl.npairs)
        q1 = np.empty((self.n, 3))
        code = self.lib.rk4(self.n, nl.npairs, nl.pi, nl.pj, *self._csr(nl), q0, dt, ref3, so,
                            rot, self.par,
                            self.wk, nl.built_at, nl.half_skin2, self.qs, self.k, q1, self.out,
                            self.Pd, self.r2, self.near2)
        if code > LIST_EXPIRED:
            raise _flag_error(code)
        return code, q1, self.out, self.Pd, self.r2[:nl.npairs], self.near2

    def hold_rk4(self, q0, dt, vw):
        """One RK4 step of (eq. 3) with held commands ``vw`` (N, 2)."""
        q1 = np.empty((self.n, 3))
        code = self.lib.hold_rk4(self.n, q0, dt, np.ascontiguousarray(vw), self.qs, self.k, q1)
        if code:
            raise _flag_error(code)
        return q1


@functools.lru_cache(maxsize=32)
def _mapped(name: str, m: int) -> ca.Function:
    return kernels.CASADI_KERNELS[name]().map(m, "serial")


class CasadiBackend:
    """The same closed loop, with the kernels evaluated by CasADi (mapped Functions)."""

    name = "casadi"

    def __init__(self, par: np.ndarray, n: int, threads: int = 1):
        self.par = np.asarray(par, dtype=float)
        self.n = n

    def _forces(self, P, nl):
        par = self.par
        d = P[nl.pi] - P[nl.pj]
        r2 = np.einsum("ij,ij->i", d, d)
        m = r2 < par[4]
        F = np.zeros((self.n, 2))
        J = np.zeros((0, 2, 2))
        if np.any(m):
            M = int(np.count_nonzero(m))
            f, jac = _mapped("pair_force", M)(d[m].T, np.tile(par[:4, None], (1, M)))
            f = np.asarray(f).T
            J = np.asarray(jac).reshape(2, M, 2).transpose(1, 0, 2)
            np.add.at(F, nl.pi[m], f)
            np.add.at(F, nl.pj[m], -f)
        return F, J, m, r2

    def rhs(self, q, ref, so, rot, nl):
        """(q_dot (N,3), out (N,4) = v, w, rho, dphi, P_d (N,2), r2 (npairs,), near2 (N,))."""
        par, n = self.par, self.n
        q = np.asarray(q, dtype=float)
        ref = np.asarray(ref, dtype=float)
        leader = par[13] != 0.0
        P = q[:, :2]
        F, J, m, r2 = self._forces(P, nl)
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
            u = Pdot[nl.pi[m]] - Pdot[nl.pj[m]]
            t = np.einsum("pab,pb->pa", J, u)
            np.add.at(dF, nl.pi[m], t)
            np.add.at(dF, nl.pj[m], -t)
        if leader:
            dF[0] = 0.0
        res = _mapped("stage_c", n)(q.T, Pr.T, Prdot.T, F.T, dF.T, so[None, :], rot.T,
                                         lit, alpha, gains, par[9], vmax, par[11], Pdot.T)
        qdot = np.asarray(res[0]).T
        out = np.column_stack([np.asarray(x).ravel() for x in res[1:5]])
        return qdot, out, Pd, r2, nl.nearest_r2(r2)

    def rk4(self, q0, dt, ref3, so, rot, nl):
        """One RK4 step; returns (code, q1, out, P_d, r2, near2) with the stage-1 outputs."""
        if not nl.valid(q0):
            return LIST_EXPIRED, None, None, None, None, None
        k1, out, Pd, r2, near2 = self.rhs(q0, ref3[0], so, rot, nl)
        qs = q0 + 0.5 * dt * k1
        if not nl.valid(qs):
            return LIST_EXPIRED, None, None, None, None, None
        k2 = self.rhs(qs, ref3[1], so, rot, nl)[0]
        qs = q0 + 0.5 * dt * k2
        if not nl.valid(qs):
            return LIST_EXPIRED, None, None, None, None, None
        k3 = self.rhs(qs, ref3[1], so, rot, nl)[0]
        qs = q0 + dt * k3
        if not nl.valid(qs):
            return LIST_EXPIRED, None, None, None, None, None
        k4 = self.rhs(qs, ref3[2], so, rot, nl)[0]
        return 0, q0 + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), out, Pd, r2, near2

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
