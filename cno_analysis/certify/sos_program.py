"""A small sum-of-squares program builder over the sparse polynomials of :mod:`.polynomial`
(solvers live only in certify/).

:class:`SOSProgram` collects identities ``target = sum_i sigma_i g_i + sum_j mu_j h_j``, with
sigma_i = z_i^T Q_i z_i (Q_i PSD) and mu_j free, matches coefficients with one sparse equality
system, hands that conic program to Clarabel directly (or, as a cross-check, through cvxpy) and
returns the numbers (:class:`SOSSolution`); it never decides whether the result is trustworthy:
:mod:`cno_analysis.certify.verify` proves that from the numbers alone.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from .polynomial import ONE, addexp, lin_add, lin_const, lin_mul, lin_scale, lin_value

__all__ = [
    "SOSProgram",
    "AffineSOSFamily",
    "SOSSolution",
    "IdentityNumbers",
    "BACKENDS",
    "svec_map",
    "unsvec",
]


@dataclass
class _Term:
    kind: str            # "sos" or "free"
    name: str
    basis: list          # Gram basis (sos) or monomials (free)
    factor: dict         # the numeric polynomial g (>= 0 on the set) or h (= 0 on the set)
    handle: object       # Gram index (sos) or list of free-variable keys (free)


@dataclass
class _Identity:
    name: str
    target: dict         # linear polynomial
    terms: list


@dataclass
class IdentityNumbers:
    """One identity's numbers after the solve: ``target`` (numeric) should equal
    sum over ``sos`` of (z^T Q z) g plus sum over ``free`` of mu h."""

    name: str
    target: dict
    sos: list = field(default_factory=list)     # (name, basis, Q, g)
    free: list = field(default_factory=list)    # (name, mu poly, h)


@dataclass
class SOSSolution:
    """What the solver returned. ``status`` is one of cvxpy's status strings ("optimal",
    "optimal_inaccurate", "infeasible", "infeasible_inaccurate", "unbounded", ...,
    "user_limit") or "solver_error: <why>", whichever backend solved; ``values`` maps free keys
    to floats; ``identities`` the numbers of every identity (empty unless a solution exists).

    Timings (seconds): ``build_time`` from the program's creation until its equality system
    is assembled (our Python), ``prepare_time`` the translation into the solver's format (cvxpy's
    canonicalisation, or stacking the Clarabel data), ``solve_time`` the solver alone."""

    status: str
    objective: float | None
    values: dict
    identities: list
    solve_time: float
    build_time: float
    n_equalities: int
    gram_sizes: list
    prepare_time: float = 0.0
    backend: str = ""


#: Backends of :meth:`SOSProgram.solve`: Clarabel called on the assembled conic data (default),
#: or the same equality system handed to cvxpy (a cross-check; ~50x slower to prepare).
BACKENDS = ("clarabel", "cvxpy")

#: Clarabel's statuses in cvxpy's vocabulary (the same table as cvxpy's Clarabel interface, so
#: both backends report a solve identically); anything else is a solver error.
_CLARABEL_STATUS = {
    "Solved": "optimal",
    "AlmostSolved": "optimal_inaccurate",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible_inaccurate",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded_inaccurate",
    "MaxIterations": "user_limit",
    "MaxTime": "user_limit",
}
_SOLVED = ("optimal", "optimal_inaccurate")


def _check_backend(backend: str, solver: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "clarabel" and solver.upper() != "CLARABEL":
        raise ValueError(f"solver must be 'CLARABEL' with backend 'clarabel' (other solvers "
                         f"go through backend='cvxpy'), got {solver!r}")


def svec_map(sizes: list, n_free: int):
    """Sparse T with x_full = T x_svec: x_full holds the free scalars, then each Gram matrix's
    m*m entries column-major (:meth:`SOSProgram._columns`); x_svec the free scalars, then each
    block's upper triangle by columns with off-diagonals times sqrt 2 (Clarabel's
    ``PSDTriangleConeT``, in which <svec X, svec Y> = trace(X Y)). Returns (T, n_svec)."""
    import scipy.sparse as spa

    rows, cols, vals = list(range(n_free)), list(range(n_free)), [1.0] * n_free
    full, tri = n_free, n_free
    r2 = 1.0 / math.sqrt(2.0)
    for m in sizes:
        for a in range(m):
            for c in range(m):
                i, j = min(a, c), max(a, c)
                rows.append(full + a + c * m)
                cols.append(tri + j * (j + 1) // 2 + i)
                vals.append(1.0 if a == c else r2)
        full += m * m
        tri += m * (m + 1) // 2
    return spa.csc_matrix((vals, (rows, cols)), shape=(full, tri)), tri


def unsvec(v: np.ndarray, m: int) -> np.ndarray:
    """The symmetric m x m matrix of a scaled svec (inverse of Clarabel's convention)."""
    i = np.array([r for col in range(m) for r in range(col + 1)], dtype=int)
    j = np.array([col for col in range(m) for _ in range(col + 1)], dtype=int)
    w = np.where(i == j, 1.0, 1.0 / math.sqrt(2.0)) * v
    Q = np.zeros((m, m))
    Q[i, j] = w
    Q[j, i] = w
    return Q


@dataclass
class _ClarabelLayout:
    """What the conic data of one variable layout need besides its equality system: the svec
    map ``T``, the cone rows ``A_psd`` (-I over the Gram columns: Clarabel's slack s = b - A x
    is then each Gram block itself) and the Gram blocks' cones."""

    sizes: list
    n_free: int
    T: object
    n_svec: int
    A_psd: object
    psd_cones: list

    @classmethod
    def of(cls, sizes, n_free):
        import clarabel
        import scipy.sparse as spa

        T, n = svec_map(sizes, n_free)
        A_psd = spa.hstack([spa.csc_matrix((n - n_free, n_free)),
                            -spa.identity(n - n_free, format="csc")], format="csc")
        cones = [clarabel.NonnegativeConeT(1) if m == 1 else clarabel.PSDTriangleConeT(m)
                 for m in sizes]
        return cls(list(sizes), n_free, T, n, A_psd, cones)

    def solve(self, A_full, b, c_free: np.ndarray):
        """min c^T x_free s.t. A_full T x = b, every Gram block PSD. Returns (status,
        objective, x_free, Gram matrices, prepare seconds, solve seconds)."""
        import clarabel
        import scipy.sparse as spa

        t0 = time.perf_counter()
        n_eq, n_psd = A_full.shape[0], self.n_svec - self.n_free
        A = spa.vstack([(A_full @ self.T).tocsc(), self.A_psd], format="csc")
        rhs = np.concatenate([b, np.zeros(n_psd)])
        cones = ([clarabel.ZeroConeT(n_eq)] if n_eq else []) + self.psd_cones
        q = np.concatenate([c_free, np.zeros(n_psd)])
        P = spa.csc_matrix((self.n_svec, self.n_svec))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        prepare = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            solution = clarabel.DefaultSolver(P, q, A, rhs, cones, settings).solve()
        except Exception as exc:  # noqa: BLE001 - a solver failure is a status, never a crash
            return (f"solver_error: {type(exc).__name__}: {exc}", None, None, None, prepare,
                    time.perf_counter() - t1)
        solve = time.perf_counter() - t1
        name = str(solution.status).split(".")[-1]
        status = _CLARABEL_STATUS.get(name, f"solver_error: Clarabel {name}")
        if status not in _SOLVED:
            objective = {"infeasible": math.inf, "infeasible_inaccurate": math.inf,
                         "unbounded": -math.inf, "unbounded_inaccurate": -math.inf}.get(status)
            return status, objective, None, None, prepare, solve
        x = np.asarray(solution.x, dtype=float)
        grams, off = [], self.n_free
        for m in self.sizes:
            k = m * (m + 1) // 2
            grams.append(unsvec(x[off:off + k], m))
            off += k
        return status, float(solution.obj_val), x[:self.n_free], grams, prepare, solve


class SOSProgram:
    """Collects SOS identities over ``nvars`` indeterminates and solves them with Clarabel.

    Examples
    --------
    >>> prog = SOSProgram(["x"])
    >>> g = prog.free("gap", 1)[0]
    >>> # x^2 - 2x + 1 - gap is SOS; maximise gap (answer 0, since min (x-1)^2 = 0)
    >>> target = lin_add(lin_const({(2,): 1.0, (1,): -2.0, (0,): 1.0}), {(0,): {g: -1.0}})
    >>> prog.identity("demo", target, [("sos", "sigma", [(0,), (1,)], {(0,): 1.0})])
    >>> sol = prog.solve({g: -1.0})
    >>> sol.status, abs(sol.values[g]) < 1e-6
    ('optimal', True)
    """

    def __init__(self, var_names):
        self.var_names = list(var_names)
        self.nvars = len(self.var_names)
        self.n_free = 0
        self.grams: list[list] = []
        self.identities: list[_Identity] = []
        self._t0 = time.perf_counter()

    def free(self, name: str, n: int) -> list:
        keys = [("f", self.n_free + i) for i in range(n)]
        self.n_free += n
        return keys

    def free_poly(self, name: str, monos) -> tuple[dict, list]:
        keys = self.free(name, len(monos))
        return {m: {k: 1.0} for m, k in zip(monos, keys)}, keys

    def gram_poly(self, basis) -> tuple[dict, int]:
        j = len(self.grams)
        self.grams.append(list(basis))
        out: dict = defaultdict(lambda: defaultdict(float))
        # z^T Q z = sum_a Q_aa z_a^2 + 2 sum_{a<b} Q_ab z_a z_b: the upper triangle suffices
        # (Q is symmetric in both backends), half the work of all m^2 entries
        for b, zb in enumerate(basis):
            for a in range(b + 1):
                out[addexp(basis[a], zb)][("g", j, a, b)] += 1.0 if a == b else 2.0
        return {m: dict(r) for m, r in out.items()}, j

    def identity(self, name: str, target: dict, terms) -> None:
        """Require ``target == sum(terms)`` coefficient-wise.

        ``terms``: tuples ``("sos", name, basis, g)`` (sigma = z^T Q z, Q PSD, times g) or
        ``("free", name, monomials, h)`` (a free polynomial times h).
        """
        rhs = []
        recorded = []
        for kind, tname, basis, factor in terms:
            if kind == "sos":
                L, j = self.gram_poly(basis)
                recorded.append(_Term("sos", tname, list(basis), factor, j))
            elif kind == "free":
                L, keys = self.free_poly(tname, basis)
                recorded.append(_Term("free", tname, list(basis), factor, keys))
            else:
                raise ValueError(f"term kind must be 'sos' or 'free', got {kind!r}")
            rhs.append(lin_mul(L, factor))
        residual = lin_add(target, lin_scale(lin_add(*rhs), -1.0)) if rhs else target
        self.identities.append(_Identity(name, target, recorded))
        self._residuals = getattr(self, "_residuals", []) + [(name, residual)]

    # -- the equality system ------------------------------------------------------------

    def _columns(self):
        """Column of every decision key: free scalars first, then each Gram matrix's m*m
        entries (column-major); and the total number of columns."""
        offsets, off = [], self.n_free
        for basis in self.grams:
            offsets.append(off)
            off += len(basis) ** 2

        def col(k):
            if k[0] == "f":
                return k[1]
            _, j, a, c = k
            return offsets[j] + a + c * len(self.grams[j])

        return col, off

    def equality_rows(self) -> dict:
        """``{(identity name, monomial): ({column: coefficient}, rhs)}``: coefficient matching
        of every identity, one row per monomial (rows that read 0 = 0 are left out)."""
        col, _ = self._columns()
        out = {}
        for name, residual in self._residuals:
            for mono, row in residual.items():
                const, coeffs = 0.0, {}
                for k, v in row.items():
                    if k == ONE:
                        const += v
                    elif v != 0.0:
                        c = col(k)
                        coeffs[c] = coeffs.get(c, 0.0) + v
                if coeffs or const != 0.0:
                    out[(name, mono)] = (coeffs, -const)
        return out

    def _matrices(self, keys: list, eq: dict | None = None):
        """(A, b) of :meth:`equality_rows` (``eq`` when already computed) in the row order
        ``keys`` (absent rows are zero)."""
        import scipy.sparse as spa

        rows, cols, vals = [], [], []
        b = np.zeros(len(keys))
        eq = self.equality_rows() if eq is None else eq
        index = {key: r for r, key in enumerate(keys)}
        extra = set(eq) - set(index)
        if extra:
            raise ValueError(f"program has rows outside the layout: {sorted(extra)[:3]}")
        for key, (coeffs, rhs) in eq.items():
            r = index[key]
            b[r] = rhs
            for c, v in coeffs.items():
                rows.append(r)
                cols.append(c)
                vals.append(v)
        return spa.csc_matrix((vals, (rows, cols)), shape=(len(keys), self._columns()[1])), b

    def _variables(self):
        """cvxpy variables (free scalars, PSD Gram matrices) and x, their stacked vector."""
        import cvxpy as cp

        xf = cp.Variable(self.n_free, name="free") if self.n_free else None
        Qs = [cp.Variable((len(bs), len(bs)), PSD=True, name=f"Q{j}")
              for j, bs in enumerate(self.grams)]
        parts = ([xf] if xf is not None else []) + [cp.vec(Q, order="F") for Q in Qs]
        return xf, Qs, cp.hstack(parts)

    def _objective(self, xf, objective):
        if not objective:
            return 0
        c = np.zeros(self.n_free)
        for k, v in objective.items():
            c[k[1]] = v
        return c @ xf

    def _objective_vector(self, objective) -> np.ndarray:
        c = np.zeros(self.n_free)
        for k, v in (objective or {}).items():
            c[k[1]] = v
        return c

    def _solution(self, status, objective, fv, Qv, *, build, prepare, solve_time, n_eq,
                  backend) -> SOSSolution:
        """Read the solver's numbers (free values ``fv``, Gram matrices ``Qv``; None unless
        solved) back into every identity (:class:`IdentityNumbers`)."""
        values: dict = {}
        idents: list = []
        if status in _SOLVED and fv is not None:
            values = {("f", i): float(fv[i]) for i in range(self.n_free)}
            for ident in self.identities:
                num = IdentityNumbers(ident.name, lin_value(ident.target, values))
                for t in ident.terms:
                    if t.kind == "sos":
                        Q = np.asarray(Qv[t.handle], dtype=float)
                        num.sos.append((t.name, t.basis, 0.5 * (Q + Q.T), t.factor))
                    else:
                        mu = {m: values[k] for m, k in zip(t.basis, t.handle)}
                        num.free.append((t.name, mu, t.factor))
                idents.append(num)
        return SOSSolution(status=status, objective=objective, values=values,
                           identities=idents, solve_time=solve_time, build_time=build,
                           n_equalities=n_eq, gram_sizes=[len(bs) for bs in self.grams],
                           prepare_time=prepare, backend=backend)

    def clarabel_layout(self) -> "_ClarabelLayout":
        """The conic layout of this program's variables (svec map and cones) for Clarabel."""
        return _ClarabelLayout.of([len(bs) for bs in self.grams], self.n_free)

    def solve(self, objective: dict | None = None, solver: str = "CLARABEL", *,
              backend: str = "clarabel") -> SOSSolution:
        """Minimise sum(objective[key] * key) subject to every identity.

        ``backend="clarabel"`` (default) hands the assembled conic program (a zero cone for
        the coefficient-matching rows, one ``PSDTriangleConeT`` per Gram block) to
        ``clarabel.DefaultSolver``; ``backend="cvxpy"`` states the same equality system in
        cvxpy and solves it with ``solver`` (Clarabel unless told), the cross-check path.
        A solver failure is reported as a status, never raised.
        """
        _check_backend(backend, solver)
        eq = self.equality_rows()
        keys = list(eq)
        A, b = self._matrices(keys, eq)
        if not _finite(A, b, self._objective_vector(objective)):
            return self._solution(_NOT_FINITE, None, None, None, build=time.perf_counter()
                                  - self._t0, prepare=0.0, solve_time=0.0, n_eq=len(keys),
                                  backend=backend)
        if backend == "clarabel":
            build = time.perf_counter() - self._t0
            status, obj, fv, Qv, prep, solve = self.clarabel_layout().solve(
                A, b, self._objective_vector(objective))
            return self._solution(status, obj, fv, Qv, build=build, prepare=prep,
                                  solve_time=solve, n_eq=len(keys), backend=backend)
        import cvxpy as cp

        xf, Qs, x = self._variables()
        prob = cp.Problem(cp.Minimize(self._objective(xf, objective)), [A @ x == b])
        build = time.perf_counter() - self._t0
        return _cvxpy_solution(self, prob, xf, Qs, solver, build=build, n_eq=len(keys))


_NOT_FINITE = "solver_error: problem data not finite"


def _finite(A, b, c) -> bool:
    """NaN or inf in the data: no solver is asked (cvxpy would raise, Clarabel stall)."""
    return bool(np.all(np.isfinite(A.data)) and np.all(np.isfinite(b))
                and np.all(np.isfinite(c)))


def _cvxpy_solution(prog: SOSProgram, prob, xf, Qs, solver, *, build, n_eq) -> SOSSolution:
    """Solve the cvxpy problem; its canonicalisation counts as preparation, not solve."""
    t1 = time.perf_counter()
    status = _solve(prob, solver)
    wall = time.perf_counter() - t1
    stats = getattr(prob, "solver_stats", None)
    solve = getattr(stats, "solve_time", None) if stats is not None else None
    solve = wall if solve is None else min(float(solve), wall)
    fv = Qv = None
    if status in _SOLVED and (xf is None or xf.value is not None):
        fv = xf.value if xf is not None else np.zeros(0)
        Qv = [np.asarray(Q.value, dtype=float) for Q in Qs]
    return prog._solution(status, None if prob.value is None else float(prob.value), fv, Qv,
                          build=build, prepare=wall - solve, solve_time=solve, n_eq=n_eq,
                          backend="cvxpy")


def _solve(prob, solver: str) -> str:
    import cvxpy as cp

    import warnings

    try:
        with warnings.catch_warnings():
            # an inaccurate solve is reported through the status, never as a stray warning
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
        return prob.status
    except cp.error.SolverError as exc:
        return f"solver_error: {exc}"


class AffineSOSFamily:
    """SOS programs whose data are affine in one scalar t, solved for many t.

    ``build(t)`` must return an :class:`SOSProgram` with the same variables and identities for
    every t and coefficients affine in t (in :mod:`cno_analysis.certify.sos`, t is the decay
    rate lam of (C1)-(C2)).

    - ``backend="clarabel"`` (default): every :meth:`solve` assembles ``build(t)``'s own
      matrices and hands them to Clarabel; the family keeps the conic layout (svec map, cones)
      of the first program and requires every later one to have the same variables (else
      ``ValueError``). Rebuilding the matrices per t costs less than interpolating them
      (``benchmarks/bench_sos.py``), and the answer is build(t)'s by construction.
    - ``backend="cvxpy"``: A(t) x = b(t) is interpolated from the programs built at ``t_a``
      and ``t_b`` and t becomes a cvxpy Parameter, so cvxpy canonicalises the problem once
      (DPP) instead of once per t. Every solve also builds the program at its own t and
      requires it to equal the interpolation (else ``ValueError``), so the family can never
      answer a problem other than ``build(t)``'s.
    """

    def __init__(self, build, t_a: float, t_b: float, objective: dict | None = None,
                 solver: str = "CLARABEL", *, backend: str = "clarabel"):
        _check_backend(backend, solver)
        if not t_a != t_b:
            raise ValueError(f"t_a and t_b must differ, got {t_a!r} and {t_b!r}")
        self.build, self.solver, self.backend = build, solver, backend
        self.objective = dict(objective or {})
        self.layout = None
        if backend == "clarabel":
            return
        import cvxpy as cp

        pa, pb = build(t_a), build(t_b)
        if ([len(g) for g in pa.grams] != [len(g) for g in pb.grams]
                or pa.n_free != pb.n_free):
            raise ValueError("build(t) must give the same variables for every t")
        self.keys = list(dict.fromkeys([*pa.equality_rows(), *pb.equality_rows()]))
        (Aa, ba), (Ab, bb) = pa._matrices(self.keys), pb._matrices(self.keys)
        self.A1, self.b1 = (Ab - Aa) / (t_b - t_a), (bb - ba) / (t_b - t_a)
        self.A0, self.b0 = Aa - t_a * self.A1, ba - t_a * self.b1
        self.t = cp.Parameter(name="t")
        self.xf, self.Qs, x = pa._variables()
        self.problem = cp.Problem(cp.Minimize(pa._objective(self.xf, objective)),
                                  [self.A0 @ x + self.t * (self.A1 @ x)
                                   == self.b0 + self.t * self.b1])

    def solve(self, t: float, prog: SOSProgram | None = None) -> SOSSolution:
        """Solve at ``t``; ``prog`` is ``build(t)`` when the caller has already built it."""
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        t0 = time.perf_counter()
        prog = self.build(t) if prog is None else prog
        if self.backend == "clarabel":
            return self._solve_clarabel(prog)
        A, b = prog._matrices(self.keys)
        dA = abs(A - (self.A0 + t * self.A1))
        scale = max(1.0, float(abs(A).max()), float(np.max(np.abs(b), initial=0.0)))
        err = max(float(dA.max()) if dA.nnz else 0.0,
                  float(np.max(np.abs(b - (self.b0 + t * self.b1)), initial=0.0)))
        if err > 1e-9 * scale:
            raise ValueError(f"build(t) is not affine in t: data differ from the interpolation "
                             f"by {err:.3g} at t = {t!r}")
        self.t.value = float(t)
        # the family's variables share prog's layout, so prog reads the numbers back
        return _cvxpy_solution(prog, self.problem, self.xf, self.Qs, self.solver,
                               build=time.perf_counter() - min(t0, prog._t0),
                               n_eq=len(self.keys))

    def _solve_clarabel(self, prog: SOSProgram) -> SOSSolution:
        sizes = [len(bs) for bs in prog.grams]
        if self.layout is None:
            self.layout = prog.clarabel_layout()
        elif sizes != self.layout.sizes or prog.n_free != self.layout.n_free:
            raise ValueError("build(t) must give the same variables for every t")
        eq = prog.equality_rows()
        keys = list(eq)
        A, b = prog._matrices(keys, eq)
        build = time.perf_counter() - prog._t0
        c = prog._objective_vector(self.objective)
        if not _finite(A, b, c):
            return prog._solution(_NOT_FINITE, None, None, None, build=build, prepare=0.0,
                                  solve_time=0.0, n_eq=len(keys), backend="clarabel")
        status, obj, fv, Qv, prep, solve = self.layout.solve(A, b, c)
        return prog._solution(status, obj, fv, Qv, build=build, prepare=prep,
                              solve_time=solve, n_eq=len(keys), backend="clarabel")
