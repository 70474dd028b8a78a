"""Sparse polynomials and a small sum-of-squares program builder (cvxpy lives only in certify/).

A numeric polynomial is a dict ``{exponent tuple: float}``. A *linear* polynomial (coefficients
affine in the decision variables) is a dict ``{exponent tuple: {key: float}}`` where ``key`` is a
decision-variable key (``("f", i)`` a free scalar, ``("g", j, a, b)`` entry (a, b) of Gram
matrix j) or ``ONE`` for the constant part.

:class:`SOSProgram` collects identities ``target = sum_i sigma_i g_i + sum_j mu_j h_j``, with
sigma_i = z_i^T Q_i z_i (Q_i PSD) and mu_j free, matches coefficients with one sparse equality
system, solves it with Clarabel and returns the numbers (:class:`SOSSolution`); it never decides
whether the result is trustworthy: :mod:`cno_analysis.certify.validate` does that from the
numbers alone.
"""

from __future__ import annotations

import itertools
import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ONE",
    "monomials",
    "padd",
    "pscale",
    "pmul",
    "pderiv",
    "peval",
    "lin_mul",
    "lin_add",
    "lin_scale",
    "lin_deriv",
    "lin_const",
    "lin_value",
    "SOSProgram",
    "AffineSOSFamily",
    "SOSSolution",
    "IdentityNumbers",
]

ONE = "1"


def monomials(nvars: int, degree: int, among: tuple[int, ...] | None = None,
              max_exp: dict[int, int] | None = None) -> list[tuple[int, ...]]:
    """All exponent tuples of total degree <= ``degree`` in the variables ``among`` (others 0),
    with optional per-variable caps ``max_exp`` {index: cap}; sorted by degree."""
    among = tuple(range(nvars)) if among is None else among
    out = []
    for exps in itertools.product(range(degree + 1), repeat=len(among)):
        if sum(exps) > degree:
            continue
        full = [0] * nvars
        for i, e in zip(among, exps):
            full[i] = e
        if max_exp and any(full[i] > cap for i, cap in max_exp.items()):
            continue
        out.append(tuple(full))
    return sorted(set(out), key=lambda e: (sum(e), e))


def _addexp(a, b):
    return tuple(x + y for x, y in zip(a, b))


# ----------------------------------------------------------------------------- numeric polys


def padd(*polys: dict) -> dict:
    out: dict = defaultdict(float)
    for p in polys:
        for m, c in p.items():
            out[m] += c
    return dict(out)


def pscale(p: dict, a: float) -> dict:
    return {m: a * c for m, c in p.items()}


def pmul(p: dict, q: dict) -> dict:
    out: dict = defaultdict(float)
    for m1, c1 in p.items():
        for m2, c2 in q.items():
            out[_addexp(m1, m2)] += c1 * c2
    return dict(out)


def pderiv(p: dict, i: int) -> dict:
    """d p / d x_i."""
    out: dict = defaultdict(float)
    for m, c in p.items():
        if m[i] > 0:
            mm = list(m)
            mm[i] -= 1
            out[tuple(mm)] += c * m[i]
    return dict(out)


def peval(p: dict, X: np.ndarray) -> np.ndarray:
    """Evaluate at the rows of ``X`` (shape (M, nvars))."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    out = np.zeros(X.shape[0])
    for m, c in p.items():
        term = np.full(X.shape[0], c)
        for i, e in enumerate(m):
            if e:
                term = term * X[:, i] ** e
        out += term
    return out


# ----------------------------------------------------------------------------- linear polys


def lin_const(p: dict) -> dict:
    """A numeric polynomial as a linear polynomial (no decision variables)."""
    return {m: {ONE: c} for m, c in p.items()}


def lin_add(*lins: dict) -> dict:
    out: dict = defaultdict(lambda: defaultdict(float))
    for L in lins:
        for m, row in L.items():
            for k, v in row.items():
                out[m][k] += v
    return {m: dict(r) for m, r in out.items()}


def lin_scale(L: dict, a: float) -> dict:
    return {m: {k: a * v for k, v in r.items()} for m, r in L.items()}


def lin_mul(L: dict, p: dict) -> dict:
    """(linear polynomial) x (numeric polynomial)."""
    out: dict = defaultdict(lambda: defaultdict(float))
    for m1, row in L.items():
        for m2, c in p.items():
            mm = _addexp(m1, m2)
            for k, v in row.items():
                out[mm][k] += v * c
    return {m: dict(r) for m, r in out.items()}


def lin_deriv(L: dict, i: int) -> dict:
    out: dict = defaultdict(lambda: defaultdict(float))
    for m, row in L.items():
        if m[i] > 0:
            mm = list(m)
            mm[i] -= 1
            for k, v in row.items():
                out[tuple(mm)][k] += v * m[i]
    return {m: dict(r) for m, r in out.items()}


def lin_value(L: dict, values: dict) -> dict:
    """Substitute decision values ``{key: float}`` (``ONE`` is 1)."""
    out = {}
    for m, row in L.items():
        out[m] = sum(v * (1.0 if k == ONE else values[k]) for k, v in row.items())
    return out


# ----------------------------------------------------------------------------- program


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
    """What the solver returned. ``status`` is cvxpy's status string; ``values`` maps free keys
    to floats; ``identities`` the numbers of every identity (empty unless a solution exists)."""

    status: str
    objective: float | None
    values: dict
    identities: list
    solve_time: float
    build_time: float
    n_equalities: int
    gram_sizes: list


class SOSProgram:
    """Collects SOS identities over ``nvars`` indeterminates and solves them with cvxpy.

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
        for a, za in enumerate(basis):
            for b, zb in enumerate(basis):
                out[_addexp(za, zb)][("g", j, a, b)] += 1.0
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

    def _matrices(self, keys: list):
        """(A, b) of :meth:`equality_rows` in the row order ``keys`` (absent rows are zero)."""
        import scipy.sparse as spa

        rows, cols, vals = [], [], []
        b = np.zeros(len(keys))
        eq = self.equality_rows()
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

    def _solution(self, prob, xf, Qs, status, build, solve_time, n_eq) -> SOSSolution:
        """Read the solver's numbers back into every identity (:class:`IdentityNumbers`)."""
        values: dict = {}
        idents: list = []
        if status in ("optimal", "optimal_inaccurate") and (xf is None or xf.value is not None):
            fv = xf.value if xf is not None else np.zeros(0)
            values = {("f", i): float(fv[i]) for i in range(self.n_free)}
            Qv = [np.asarray(Q.value, dtype=float) for Q in Qs]
            for ident in self.identities:
                num = IdentityNumbers(ident.name, lin_value(ident.target, values))
                for t in ident.terms:
                    if t.kind == "sos":
                        Q = Qv[t.handle]
                        num.sos.append((t.name, t.basis, 0.5 * (Q + Q.T), t.factor))
                    else:
                        mu = {m: values[k] for m, k in zip(t.basis, t.handle)}
                        num.free.append((t.name, mu, t.factor))
                idents.append(num)
        return SOSSolution(status=status, objective=None if prob.value is None else
                           float(prob.value), values=values, identities=idents,
                           solve_time=solve_time, build_time=build, n_equalities=n_eq,
                           gram_sizes=[len(bs) for bs in self.grams])

    def solve(self, objective: dict | None = None, solver: str = "CLARABEL") -> SOSSolution:
        """Minimise sum(objective[key] * key) subject to every identity; Clarabel by default."""
        import cvxpy as cp

        keys = list(self.equality_rows())
        A, b = self._matrices(keys)
        xf, Qs, x = self._variables()
        prob = cp.Problem(cp.Minimize(self._objective(xf, objective)), [A @ x == b])
        build = time.perf_counter() - self._t0
        t1 = time.perf_counter()
        status = _solve(prob, solver)
        return self._solution(prob, xf, Qs, status, build, time.perf_counter() - t1, len(keys))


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
    """SOS programs whose data are affine in one scalar t, compiled once and re-solved.

    ``build(t)`` must return an :class:`SOSProgram` with the same variables and identities for
    every t and coefficients affine in t (in :mod:`cno_analysis.certify.sos`, t is the decay
    rate lam of (C1)-(C2)). The equality system A(t) x = b(t) is interpolated from the programs
    built at ``t_a`` and ``t_b``, and t becomes a cvxpy Parameter, so cvxpy canonicalises the
    problem once (DPP) instead of once per t. Every :meth:`solve` also builds the program at its
    own t and requires it to equal the interpolation (else ``ValueError``), so the family can
    never answer a problem other than ``build(t)``'s.
    """

    def __init__(self, build, t_a: float, t_b: float, objective: dict | None = None,
                 solver: str = "CLARABEL"):
        import cvxpy as cp

        if not t_a != t_b:
            raise ValueError(f"t_a and t_b must differ, got {t_a!r} and {t_b!r}")
        self.build, self.solver = build, solver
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
        t0 = time.perf_counter()
        prog = self.build(t) if prog is None else prog
        A, b = prog._matrices(self.keys)
        dA = abs(A - (self.A0 + t * self.A1))
        scale = max(1.0, float(abs(A).max()), float(np.max(np.abs(b), initial=0.0)))
        err = max(float(dA.max()) if dA.nnz else 0.0,
                  float(np.max(np.abs(b - (self.b0 + t * self.b1)), initial=0.0)))
        if err > 1e-9 * scale:
            raise ValueError(f"build(t) is not affine in t: data differ from the interpolation "
                             f"by {err:.3g} at t = {t!r}")
        self.t.value = float(t)
        build = time.perf_counter() - t0
        t1 = time.perf_counter()
        status = _solve(self.problem, self.solver)
        # the family's variables share prog's layout, so prog reads the numbers back
        return prog._solution(self.problem, self.xf, self.Qs, status, build,
                              time.perf_counter() - t1, len(self.keys))