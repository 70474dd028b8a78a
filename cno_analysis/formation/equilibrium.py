"""N-robot equilibria of the desired trajectory (eq. 10) with a fixed reference point.

With a common fixed reference P_r, robot i is at rest when it sits on its desired point,
P_i = P_r + alpha1 F_i (eq. 10 with s_oi = 0), F_i the formation force of (eq. 7). For symmetric
sensing these rest points are exactly the stationary points of (``proofs/formation.md``)::

    Phi(P) = sum_i |P_i - P_r|^2 / (2 alpha1) + 1/2 sum_{i != j, sensed} u(|P_i - P_j|),

because grad_i Phi = (P_i - P_r)/alpha1 - F_i. In the pure-potential limit alpha1 -> inf the
pull vanishes and Phi is the interaction energy alone.

Every potential value, force and force Jacobian comes from the CasADi model
(:func:`cno_analysis.model.symbolic.pair_potential` and :func:`~cno_analysis.model.symbolic.pair_force`,
composed in :func:`cno_analysis.model.compiled.pair_terms`), evaluated either by C code CasADi
generates from that Function (``backend="compiled"``, the default: one pass over the candidate
pairs applies the cut-off and sums gradient, force scale and diagonal Hessian blocks; the
off-diagonal blocks are scattered into a dense or CSR Hessian, also in C) or by the mapped
CasADi Functions (``backend="casadi"``, numpy scatter); the two agree to rounding.

Local minima are found by L-BFGS down to a coarse residual, then a line-search Newton method on
the exact Hessian made positive definite by a shift (:func:`_newton`), then the same Newton
iteration on the frozen set of sensed pairs until the pairs sensed at the result are the ones
used (active-set consistency). The residual ||grad Phi||_inf is returned as evidence and
decides convergence. scipy's trust-region methods remain available (``method=``).
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
import scipy.sparse as sp
from scipy.sparse.linalg import ArpackNoConvergence
from scipy.spatial import cKDTree

from ..model import compiled as cmp
from . import _blas
from ..model import numeric as num

__all__ = [
    "GRAD_RTOL",
    "GRAD_ATOL",
    "ZERO_EIG_RTOL",
    "CUTOFF_BAND",
    "CONVERGED",
    "NOT_CONVERGED",
    "BACKENDS",
    "METHODS",
    "pair_terms",
    "sensed_pairs",
    "PhiTerms",
    "phi_terms",
    "LocalMinimum",
    "minimize_phi",
    "SpacingStats",
    "spacing_stats",
    "Spectrum",
    "hessian_spectrum",
    "CutoffPair",
    "cutoff_pairs",
    "Equilibrium",
    "initial_configurations",
    "solve_equilibrium",
]

#: Convergence: ||grad Phi||_inf <= GRAD_RTOL * force_scale, where force_scale is the largest
#: sum of magnitudes that cancel in one robot's gradient, max_i (|P_i - P_r|/alpha1 +
#: sum_j |f_ij|) (see :class:`PhiTerms`). Rounding alone leaves ~N eps force_scale
#: (<= 1e3 * 1.1e-16 = 1e-13 relative); 1e-10 is three orders above that. It is relative
#: because collapsed clusters (catastrophic sets) sum N ~ 1e3 forces of size ~10.
GRAD_RTOL = 1e-8
#: Floor of the absolute tolerance (a configuration with no force at all).
GRAD_ATOL = 1e-12
#: A Hessian eigenvalue is "zero" when |lambda| <= ZERO_EIG_RTOL * max|lambda|. Dense eigvalsh
#: errs by ~2N eps ||H|| (<= 5e-13 relative at N = 1000); an exact zero mode evaluated at a
#: point with relative residual GRAD_RTOL moves by ~GRAD_RTOL = 1e-10 relative. 1e-9 is above
#: both. Collapsed clusters of catastrophic sets have genuinely soft modes (1e-7 relative at
#: N = 20 for the Fig. 5 set), which this keeps apart from zero; ``min_eigenvalue`` shows them.
ZERO_EIG_RTOL = 1e-9
#: Pairs with | |P_i - P_j| - s_d | <= CUTOFF_BAND * s_d are reported (issue 4: "within 5%").
CUTOFF_BAND = 0.05
#: The trust-region stage is asked for ||grad Phi||_2 <= TRUST_GTOL_FACTOR * tolerance (it
#: usually stops earlier, when the decrease of Phi drowns in rounding); a Levenberg-Marquardt
#: polish on the residual then finishes (see :func:`_newton_polish`). Asking the trust region
#: for the full accuracy matters on soft, anharmonic modes, where a Newton step overshoots.
TRUST_GTOL_FACTOR = 0.1
#: Rounds of "freeze the sensed pairs, polish, re-sense" before giving up on consistency.
MAX_ACTIVE_SET_ROUNDS = 8
#: Above this number of unknowns the Hessian spectrum uses a sparse Lanczos iteration (dense
#: eigvalsh of 4400 unknowns takes about 10 s here; Lanczos for the lowest eigenvalues of a
#: formation's clustered spectrum can take minutes, so it is the fallback, not the default).
DENSE_SPECTRUM_MAX = 4400
#: Swarms up to this size get SMALL_N_STARTS starts, and each start's end point its spectrum.
SMALL_N = 50
SMALL_N_STARTS = 16
#: ARPACK restarts allowed per Lanczos call; past them the spectrum is reported unknown.
LANCZOS_MAXITER = 300
#: Above this number of unknowns the minimiser uses trust-krylov (Hessian-vector products).
DENSE_SOLVER_MAX = 1200
#: Solvers of :func:`minimize_phi` (the first is the default).
METHODS = ("newton", "trust-krylov", "trust-exact")
#: Newton (:func:`_newton`): smallest shift tau / max|H_kk| tried; rounding of the Cholesky
#: factors is ~1e-16 relative, and the softest genuine modes seen (collapsed clusters of the
#: Fig. 5 set) are ~1e-9 relative, so 1e-12 leaves the Newton step intact.
NEWTON_TAU_FLOOR = 1e-12
#: First shift / max|H_kk| tried after a failed factorisation (then x10 per failure).
NEWTON_TAU_START = 1e-6
NEWTON_MAX_SHIFTS = 40
#: Up to this many unknowns the Newton systems are factored densely (LAPACK Cholesky beats
#: SuperLU there: measured 3 ms vs 20 ms at 600 unknowns, short-range set).
DENSE_FACTOR_MAX = 3000
NEWTON_MAX_BACKTRACKS = 30
#: Stage 1 of "newton" (:func:`_descend`): L-BFGS until ||grad Phi||_inf <= this times the
#: force scale of the start, at most DESCENT_MAX_ITER iterations.
DESCENT_RTOL = 1e-3
DESCENT_MAX_ITER = 3000
#: Restarts of L-BFGS with the target re-set from the current force scale.
DESCENT_ROUNDS = 6
#: Skin of the L-BFGS stage's neighbour list, in units of s_d (:class:`_NeighbourList`).
NEIGHBOUR_SKIN = 0.1
#: Stage 1 alternates L-BFGS and Newton at most HYBRID_ROUNDS times: Newton hands back to
#: L-BFGS after NEWTON_BAIL_COUNT consecutive steps with shift tau > NEWTON_BAIL_TAU max|H_kk|
#: (measured, short-range set, N = 1000 from a random disc: 177 Newton steps at tau ~ 0.01-0.1
#: max|H_kk|, 21 s, where L-BFGS steps cost 5 ms).
HYBRID_ROUNDS = 4
NEWTON_BAIL_TAU = 1e-3
NEWTON_BAIL_COUNT = 3
#: Sufficient-decrease constant of the Armijo test.
NEWTON_ARMIJO = 1e-4
#: Largest displacement of one robot in one Newton step, in units of the pair spacing r*.
NEWTON_STEP_CAP = 1.0
#: Iteration cap of the sparse least-squares solve inside one Levenberg-Marquardt step.
LSMR_MAXITER = 2000

#: Pair-term backends: C generated by CasADi from the model, or the mapped CasADi Functions.
BACKENDS = ("compiled", "casadi")

CONVERGED = "converged"
NOT_CONVERGED = "not_converged"


# ----------------------------------------------------------------------------- pair terms

def pair_terms() -> ca.Function:
    """u, f = -grad u and df/dd for one pair, composed from the model's named Functions.

    Inputs ``d`` (2,) = P_i - P_j and ``potential`` (4,); outputs ``u``, ``f`` (2,) (eq. 7) and
    ``jacobian`` (2, 2). The Hessian of u(|d|) is ``-jacobian``. It is
    :func:`cno_analysis.model.compiled.pair_terms`, which calls
    :func:`~cno_analysis.model.symbolic.pair_potential` and
    :func:`~cno_analysis.model.symbolic.pair_force`; the compiled backend is C code CasADi
    generates from this very Function.
    """
    return cmp.pair_terms()


@functools.lru_cache(maxsize=32)
def _mapped_pair_terms(m: int) -> ca.Function:
    # ``potential`` is repeated (one copy for all m pairs), so only d is batched.
    return pair_terms().map("pair_terms_map", "serial", m, [1], [])


def _padded(m: int) -> int:
    return max(64, 1 << (m - 1).bit_length())


_warned_fallback = [False]


def _backend(backend: str | None) -> str:
    """``"compiled"`` (C generated by CasADi) or ``"casadi"`` (the mapped Functions).

    ``None`` picks compiled when a C compiler works, else casadi with one RuntimeWarning
    (results agree to rounding, ``tests/test_formation.py``); an explicit ``"compiled"``
    without a compiler raises :class:`~cno_analysis.model.compiled.CompilerUnavailable`.
    """
    if backend is None:
        try:
            cmp.load()
            return "compiled"
        except cmp.CompilerUnavailable as exc:
            if not _warned_fallback[0]:
                _warned_fallback[0] = True
                warnings.warn(f"formation solver falls back to the (slow) mapped CasADi "
                              f"Functions: {exc}", RuntimeWarning, stacklevel=3)
            return "casadi"
    if backend not in BACKENDS:
        raise ValueError(f"`backend` must be one of {BACKENDS}, got {backend!r}")
    if backend == "compiled":
        cmp.load()
    return backend


def _eval_pairs(d: np.ndarray, theta: np.ndarray, backend: str | None = None):
    """Evaluate :func:`pair_terms` on the rows of ``d`` (M, 2).

    Returns u (M,), f (M, 2), jac (M, 2, 2). ``backend="casadi"`` goes through CasADi's
    buffer API with sizes padded to a power of two (only a handful of mapped Functions are ever
    built); ``"compiled"`` calls the generated C (see :func:`_backend`).
    """
    d = np.asarray(d, dtype=float).reshape(-1, 2)
    m = d.shape[0]
    if m == 0:
        return np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2, 2))
    if _backend(backend) == "compiled":
        return cmp.load().pair_batch(d, theta)
    mp = _padded(m)
    D = np.ones((mp, 2))           # padding rows: any finite d
    D[:m] = d
    th = np.ascontiguousarray(theta, dtype=float)
    U = np.empty(mp)
    F = np.empty((mp, 2))
    J = np.empty((mp, 4))
    buf, trigger = _mapped_pair_terms(mp).buffer()
    # CasADi is column-major: a (2, mp) matrix is an (mp, 2) C-contiguous array.
    buf.set_arg(0, memoryview(D))
    buf.set_arg(1, memoryview(th))
    buf.set_res(0, memoryview(U))
    buf.set_res(1, memoryview(F))
    buf.set_res(2, memoryview(J))
    trigger()
    # Each 2x2 Jacobian is stored column-major: [J00, J10, J01, J11].
    jac = J[:m].reshape(m, 2, 2).transpose(0, 2, 1)
    return U[:m], F[:m], jac


@functools.lru_cache(maxsize=8)
def _all_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(n, 1)
    i = i.astype(np.int64)
    j = j.astype(np.int64)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def _candidate_pairs(P: np.ndarray, sensing_distance: float,
                     sort: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j), i < j, that include every pair with |P_i - P_j| < s_d.

    All pairs (sorted by (i, j)) when s_d is infinite, N <= 64 or the bounding box is shorter
    than s_d across; else a k-d tree query (|d| <= s_d), sorted by (i, j) when ``sort``.
    """
    n = P.shape[0]
    if n < 2:
        z = np.zeros(0, dtype=np.int64)
        return z, z
    if not math.isfinite(sensing_distance) or n <= 64:
        return _all_pairs(n)
    span = np.ptp(P, axis=0)
    if float(np.hypot(span[0], span[1])) < sensing_distance:
        return _all_pairs(n)
    pairs = cKDTree(P).query_pairs(sensing_distance, output_type="ndarray").astype(np.int64)
    if pairs.size == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z
    lo = np.minimum(pairs[:, 0], pairs[:, 1])
    hi = np.maximum(pairs[:, 0], pairs[:, 1])
    if not sort:
        return lo, hi
    order = np.argsort(lo * n + hi, kind="stable")
    return np.ascontiguousarray(lo[order]), np.ascontiguousarray(hi[order])


def sensed_pairs(P: np.ndarray, sensing_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (i, j), i < j, sorted by (i, j), of the pairs with |P_i - P_j| < s_d.

    The strict inequality matches :func:`cno_analysis.model.symbolic.sensed` (the cut-off of
    Sec. 3.1).
    """
    P = np.asarray(P, dtype=float)
    i, j = _candidate_pairs(P, sensing_distance)
    if math.isfinite(sensing_distance) and len(i):
        d = P[i] - P[j]
        keep = np.einsum("ij,ij->i", d, d) < sensing_distance ** 2
        i, j = i[keep], j[keep]
    return i, j


@dataclass
class PhiTerms:
    """Phi, its gradient and Hessian at one configuration.

    Attributes
    ----------
    value : float
        Phi(P).
    gradient : ndarray, shape (2N,)
        Interleaved (x_0, y_0, x_1, ...).
    hessian : ndarray (2N, 2N) or scipy.sparse.csr_matrix or None
    interaction : float
        The interaction part 1/2 sum_{i != j} u.
    n_pairs : int
        Number of sensed pairs.
    force_scale : float
        max_i (|P_i - P_r|/alpha1 + sum_j |f_ij|): the size of the terms that cancel in
        grad_i Phi at an equilibrium, the scale of its rounding error.
    """

    value: float
    gradient: np.ndarray
    hessian: object
    interaction: float
    n_pairs: int
    force_scale: float = 0.0
    #: Rounding scale of ``value``: eps * sqrt(M + N) * (sum |u| + pull energy), M pairs.
    value_noise: float = 0.0
    #: The interacting pairs (i, j) used (sorted by (i, j) unless given otherwise); None when
    #: only their number was kept (compiled backend, no Hessian).
    pairs: tuple | None = None

    def tolerance(self, rtol: float | None = None) -> float:
        """Absolute tolerance on ||grad Phi||_inf: ``rtol * force_scale`` (default GRAD_RTOL)."""
        return max((GRAD_RTOL if rtol is None else rtol) * self.force_scale, GRAD_ATOL)


def phi_terms(P, potential, alpha1: float = math.inf, reference=(0.0, 0.0), *,
              hessian: bool = True, sparse: bool | None = None, pairs=None,
              backend: str | None = None, candidates=None) -> PhiTerms:
    """Evaluate Phi, grad Phi and (optionally) the Hessian of Phi at positions ``P``.

    Parameters
    ----------
    P : array_like, shape (N, 2)
    potential : PotentialParams
        Gaussian potential (eq. 6-7) and ``sensing_distance`` (inf: no cut-off).
    alpha1 : float
        Formation gain of (eq. 10); ``math.inf`` is the pure-potential limit (no pull).
    reference : (2,)
        The fixed reference point P_r.
    hessian : bool
        Also assemble the Hessian.
    sparse : bool or None
        Hessian format; ``None`` picks sparse when fewer than half of the N(N-1)/2 pairs are
        sensed (then the csr matrix has fewer stored entries than the dense one).
    pairs : (i, j) index arrays, optional
        Use this frozen set of interacting pairs instead of the sensed ones (the smooth
        branch of Phi on which the polish works; see :func:`minimize_phi`).
    backend : {"compiled", "casadi"} or None
        Pair terms from C generated by CasADi, or from the mapped CasADi Functions
        (see :func:`_backend`); the numbers agree to rounding.
    candidates : (i, j) index arrays, optional
        Compiled backend: a superset of the sensed pairs (a neighbour list with a skin, see
        :class:`_NeighbourList`) to which the cut-off is applied, instead of a fresh k-d tree.

    Returns
    -------
    PhiTerms

    Notes
    -----
    grad_i Phi = (P_i - P_r)/alpha1 - F_i with F_i of (eq. 7), so grad Phi = 0 is the rest
    condition P_i = P_r + alpha1 F_i of (eq. 10).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> t = phi_terms([[0.0, 0.0], [0.5, 0.0]], DEFAULT.potential)
    >>> round(t.value, 6)  # u(0.5) = e^{-2.5} - e^{-0.25}
    -0.696716
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2:
        raise ValueError(f"`P` must have shape (N, 2), got {P.shape}")
    n = P.shape[0]
    theta = num.theta(potential)
    pr = np.asarray(reference, dtype=float).reshape(1, 2)
    pull = 0.0 if math.isinf(alpha1) else 1.0 / alpha1
    if _backend(backend) == "compiled":
        if pairs is None and candidates is not None and not (hessian and sparse is not False):
            ci, cj = candidates
            sd = potential.sensing_distance
        elif pairs is None:
            # Sorted pairs only where the CSR scatter needs them.
            ci, cj = _candidate_pairs(P, potential.sensing_distance,
                                      sort=hessian and sparse is not False)
            sd = potential.sensing_distance
        else:
            ci, cj = pairs
            sd = math.inf
        interaction, u_abs, grad, mag, diag, used, jac, n_used = cmp.load().phi_pairs(
            P, ci, cj, theta, sd, want_jac=hessian)
        if used is None:
            used = (ci, cj) if pairs is not None else None
        i, j = used if used is not None else (None, None)
        diag = diag.reshape(n, 4)
    else:
        i, j = sensed_pairs(P, potential.sensing_distance) if pairs is None else pairs
        u, f, jac3 = _eval_pairs(P[i] - P[j], theta, "casadi")
        interaction = float(np.sum(u))
        u_abs = float(np.sum(np.abs(u)))
        grad = np.zeros((n, 2))
        for c in range(2):
            # d/dP_i u(|P_i - P_j|) = -f, d/dP_j = +f
            grad[:, c] = (np.bincount(j, weights=f[:, c], minlength=n)
                          - np.bincount(i, weights=f[:, c], minlength=n))
        fn = np.linalg.norm(f, axis=1)
        mag = np.bincount(i, weights=fn, minlength=n) + np.bincount(j, weights=fn, minlength=n)
        jac = jac3.transpose(0, 2, 1).reshape(-1, 4)   # column-major blocks, as compiled
        diag = None
        used, n_used = (i, j), len(i)
    value = interaction
    noise_terms = u_abs
    if pull:
        dev = P - pr
        e_pull = 0.5 * pull * float(np.sum(dev * dev))
        value += e_pull
        noise_terms += e_pull
        grad += pull * dev
        mag = mag + pull * np.linalg.norm(dev, axis=1)
    H = None
    if hessian:
        if sparse is None:
            sparse = n_used < n * (n - 1) / 4
        H = _assemble_hessian(n, i, j, jac, diag, pull, sparse, compiled=diag is not None)
    noise = float(np.finfo(float).eps) * math.sqrt(n_used + n + 1) * noise_terms
    return PhiTerms(value, grad.ravel(), H, interaction, n_used,
                    float(mag.max()) if n else 0.0, noise, used)


def _block_diagonal(n, i, j, jac):
    """Diagonal Hessian blocks (N, 4) column-major: -sum of the pair blocks touching each robot."""
    diag = np.zeros((n, 4))
    for e in range(4):
        w = jac[:, e]
        diag[:, e] = -(np.bincount(i, weights=w, minlength=n) + np.bincount(j, weights=w, minlength=n))
    return diag


def _is_sorted_pairs(i, j, n) -> bool:
    if len(i) < 2:
        return bool(np.all(np.asarray(i) < np.asarray(j)))
    key = np.asarray(i, dtype=np.int64) * n + np.asarray(j, dtype=np.int64)
    return bool(np.all(np.asarray(i) < np.asarray(j)) and np.all(np.diff(key) > 0))


def _assemble_hessian(n, i, j, jac, diag, pull, sparse, compiled=True):
    """Hessian of Phi from the pair blocks ``jac`` (M, 4), column-major per pair.

    The Hessian of u(|P_i - P_j|) is -J on blocks (i, i), (j, j) and +J on (i, j), (j, i).
    The scatter runs in the compiled library when it is loaded, else in numpy.
    """
    if diag is None:
        diag = _block_diagonal(n, i, j, jac)
    else:
        diag = diag.copy()
    diag[:, 0] += pull
    diag[:, 3] += pull
    lib = cmp.load() if compiled else None
    if not sparse:
        if lib is not None:
            return lib.dense_hessian(n, i, j, jac, diag)
        jb = jac.reshape(-1, 2, 2).transpose(0, 2, 1)      # row-major blocks
        H4 = np.zeros((n, n, 2, 2))
        H4[i, j] = jb
        H4[j, i] = jb.transpose(0, 2, 1)
        H4[np.arange(n), np.arange(n)] = diag.reshape(n, 2, 2).transpose(0, 2, 1)
        return H4.transpose(0, 2, 1, 3).reshape(2 * n, 2 * n)
    if lib is not None:
        if not _is_sorted_pairs(i, j, n):
            order = np.lexsort((np.maximum(i, j), np.minimum(i, j)))
            i, j = np.minimum(i, j)[order], np.maximum(i, j)[order]
            jac = jac[order]
        indptr, indices, data = lib.csr_hessian(n, i, j, jac, diag)
        H = sp.csr_matrix((data, indices, indptr), shape=(2 * n, 2 * n))
        H.has_sorted_indices = True
        return H
    jb = jac.reshape(-1, 2, 2).transpose(0, 2, 1)
    ab_r = np.array([0, 0, 1, 1])
    ab_c = np.array([0, 1, 0, 1])
    blocks_i = np.concatenate([i, j, np.arange(n)])
    blocks_j = np.concatenate([j, i, np.arange(n)])
    vals = np.concatenate([jb.reshape(-1, 4), jb.transpose(0, 2, 1).reshape(-1, 4),
                           diag.reshape(n, 2, 2).transpose(0, 2, 1).reshape(-1, 4)])
    rows = (2 * blocks_i[:, None] + ab_r[None, :]).ravel()
    cols = (2 * blocks_j[:, None] + ab_c[None, :]).ravel()
    return sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(2 * n, 2 * n))


# ----------------------------------------------------------------------------- minimisation

@dataclass(frozen=True)
class LocalMinimum:
    """Outcome of one local minimisation of Phi.

    ``status`` is :data:`CONVERGED` when ||grad Phi||_inf <= ``tolerance`` at the returned
    point, else :data:`NOT_CONVERGED` (the point is then not an equilibrium and must not be used
    as one). ``residual`` is ||grad Phi||_inf there, recomputed after the solver returned;
    ``tolerance`` = GRAD_RTOL * force_scale (see :class:`PhiTerms`).
    """

    status: str
    message: str
    positions: np.ndarray
    phi: float
    residual: float
    iterations: int
    evaluations: int
    method: str
    wall_time_s: float
    tolerance: float = 0.0

    @property
    def success(self) -> bool:
        return self.status == CONVERGED


@_blas.limited()
def minimize_phi(P0, potential, alpha1: float = math.inf, reference=(0.0, 0.0), *,
                 rtol: float = GRAD_RTOL, max_iter: int = 500,
                 method: str | None = None, backend: str | None = None) -> LocalMinimum:
    """Local minimum of Phi from ``P0`` by Newton's method on the exact Hessian.

    Parameters
    ----------
    P0 : array_like, shape (N, 2)
        Start.
    potential, alpha1, reference
        As in :func:`phi_terms`.
    rtol : float
        Required ||grad Phi||_inf relative to the force scale (default :data:`GRAD_RTOL`).
    max_iter : int
        Iteration cap of each stage.
    method : {"newton", "trust-krylov", "trust-exact"} or None
        ``None`` is "newton": a line-search Newton method on the exact (sparse or dense)
        Hessian, made positive definite by the smallest shift tau I that lets a Cholesky
        factorisation (dense LAPACK, or sparse LU with diagonal pivots) succeed; see
        :func:`_newton`. "trust-krylov" / "trust-exact" are scipy's trust-region methods
        followed by a Levenberg-Marquardt polish (the earlier solver, kept for comparison:
        :file:`benchmarks/bench_equilibrium_n1000.py`).
    backend : {"compiled", "casadi"} or None
        Pair terms, see :func:`phi_terms`.

    Returns
    -------
    LocalMinimum
    """
    t0 = time.perf_counter()
    P0 = np.asarray(P0, dtype=float)
    n = P0.shape[0]
    if method is None:
        method = "newton"
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}, got {method!r}")
    backend = _backend(backend)
    count = [0]

    def trust_region(x, pairs, meth):
        cache: dict = {}

        def terms(z):
            key = z.tobytes()
            if cache.get("key") != key:
                count[0] += 1
                cache["key"] = key
                cache["t"] = phi_terms(z.reshape(n, 2), potential, alpha1, reference,
                                       pairs=pairs, backend=backend)
            return cache["t"]

        def dense_hessian(z):
            H = terms(z).hessian
            return H.toarray() if sp.issparse(H) else H

        second = ({"hess": dense_hessian} if meth == "trust-exact" else
                  {"hessp": lambda z, p: terms(z).hessian @ p})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the status is judged below from the residual
            return so.minimize(lambda z: terms(z).value, x, jac=lambda z: terms(z).gradient,
                               method=meth, **second,
                               options={"gtol": TRUST_GTOL_FACTOR * terms(x).tolerance(rtol),
                                        "maxiter": max_iter})

    # The Newton systems are factored densely up to DENSE_FACTOR_MAX unknowns: assemble so.
    fmt = False if 2 * n <= DENSE_FACTOR_MAX else None

    def count_eval(z, nl):
        count[0] += 1
        P = z.reshape(n, 2)
        return phi_terms(P, potential, alpha1, reference, hessian=False, backend=backend,
                         candidates=nl(P) if nl is not None else None)

    def evaluate(z, pairs, hessian=True):
        count[0] += 1
        return phi_terms(z.reshape(n, 2), potential, alpha1, reference, hessian=hessian,
                         pairs=pairs, backend=backend, sparse=fmt)

    x = P0.ravel().copy()
    if n < 2 and math.isinf(alpha1):
        t = phi_terms(P0, potential, alpha1, reference, hessian=False, backend=backend)
        return LocalMinimum(CONVERGED, "a single robot without pull is at rest anywhere",
                            P0.copy(), t.value, float(np.max(np.abs(t.gradient), initial=0.0)),
                            0, 1, "none", time.perf_counter() - t0, t.tolerance(rtol))
    if method == "newton":
        methods = ["newton"]
    else:
        methods = [method] + (["trust-exact"] if method != "trust-exact"
                              and 2 * n <= DENSE_SOLVER_MAX else [])
    step_cap = NEWTON_STEP_CAP * _reference_spacing(potential)
    iterations = 0
    consistent = False
    rounds = 0
    for meth in methods:
        # Stage 1: minimise Phi itself, cut-off included.
        if meth == "newton":
            nl = (_NeighbourList(potential.sensing_distance,
                                 NEIGHBOUR_SKIN * potential.sensing_distance)
                  if backend == "compiled" and math.isfinite(potential.sensing_distance) else None)
            # L-BFGS, then Newton; where Newton needs a large shift (strongly indefinite
            # Hessian: its steps are gradient steps at the price of a factorisation), back to
            # L-BFGS with a 10x tighter target.
            drtol = DESCENT_RTOL
            for _hybrid in range(HYBRID_ROUNDS):
                x, k = _descend(x, lambda z: count_eval(z, nl), max_iter, drtol)
                iterations += k
                x, k, bailed = _newton(x, lambda z, h=True: evaluate(z, None, h), rtol,
                                       max_iter, step_cap,
                                       bail_tau=NEWTON_BAIL_TAU if _hybrid < HYBRID_ROUNDS - 1
                                       else None)
                iterations += k
                if not bailed:
                    break
                drtol *= 0.1
            k = 0
        else:
            res = trust_region(x, None, meth)
            x, k = np.asarray(res.x, dtype=float), int(res.nit)
        iterations += k
        # Stage 2 (active set): freeze the sensed pairs, minimise that smooth branch of Phi and
        # polish it, re-sense; a point is a rest point of (eq. 10) only when the pairs sensed
        # there are the frozen ones and the residual is small.
        consistent = False
        rounds = 0
        for rounds in range(1, MAX_ACTIVE_SET_ROUNDS + 1):
            frozen = sensed_pairs(x.reshape(n, 2), potential.sensing_distance)
            if meth == "newton":
                x, k, _ = _newton(x, lambda z, h=True, fz=frozen: evaluate(z, fz, h), rtol,
                                  max_iter, step_cap)
            else:
                tol = phi_terms(x.reshape(n, 2), potential, alpha1, reference, hessian=False,
                                pairs=frozen, backend=backend).tolerance(rtol)
                if rounds > 1:
                    res = trust_region(x, frozen, meth)
                    x = np.asarray(res.x, dtype=float)
                    iterations += int(res.nit)
                x, k = _newton_polish(x, n, potential, alpha1, reference, tol, pairs=frozen,
                                      backend=backend)
            iterations += k
            now = sensed_pairs(x.reshape(n, 2), potential.sensing_distance)
            consistent = (len(now[0]) == len(frozen[0]) and np.array_equal(now[0], frozen[0])
                          and np.array_equal(now[1], frozen[1]))
            if consistent:
                break
        t = phi_terms(x.reshape(n, 2), potential, alpha1, reference, hessian=False,
                      backend=backend)
        if consistent and float(np.max(np.abs(t.gradient))) <= t.tolerance(rtol):
            method = meth
            break
    final = phi_terms(x.reshape(n, 2), potential, alpha1, reference, hessian=False,
                      backend=backend)
    residual = float(np.max(np.abs(final.gradient)))
    tol = final.tolerance(rtol)
    ok = math.isfinite(residual) and residual <= tol and consistent
    why = "" if consistent else "; the sensed pairs kept changing (a pair sits at the cut-off)"
    msg = (f"||grad Phi||_inf = {residual:.3g} <= {tol:.3g} after {iterations} iterations "
           f"({rounds} active-set round(s))" if ok else
           f"||grad Phi||_inf = {residual:.3g} (required <= {tol:.3g}) after {iterations} "
           f"iterations, {rounds} active-set round(s){why}")
    return LocalMinimum(CONVERGED if ok else NOT_CONVERGED, msg, x.reshape(n, 2), final.value,
                        residual, iterations, count[0], method, time.perf_counter() - t0, tol)


def _cholesky(H, tau: float):
    """Factor H + tau I if it is positive definite; return a solver ``b -> (H + tau I)^-1 b``
    or None.

    Dense: LAPACK Cholesky (dpotrf). Sparse: SuperLU with diagonal pivots only (threshold 0)
    on a symmetric ordering, so L U = L D L^T and H + tau I is positive definite iff every
    pivot is positive (Sylvester's law of inertia); a zero or off-diagonal pivot counts as
    failure.
    """
    if sp.issparse(H) and H.shape[0] <= DENSE_FACTOR_MAX:
        H = H.toarray()
    if sp.issparse(H):
        import scipy.sparse.linalg as spla

        A = (H + tau * sp.identity(H.shape[0], format="csr")).tocsc()
        try:
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
        except RuntimeError:        # exactly singular
            return None
        if not np.array_equal(lu.perm_r, lu.perm_c):
            return None
        if not np.all(lu.U.diagonal() > 0):
            return None
        return lu.solve
    A = np.array(H, dtype=float, order="F", copy=True)
    A.flat[::A.shape[0] + 1] += tau
    c, info = sla.lapack.dpotrf(A, lower=False, clean=False, overwrite_a=True)
    if info != 0:
        return None
    return lambda b: sla.lapack.dpotrs(c, b, lower=False)[0]


class _NeighbourList:
    """Pairs within s_d + skin of a reference configuration, rebuilt only when some robot has
    moved more than skin / 2 since: every pair closer than s_d now is in the list (each end
    moved < skin / 2), so applying the cut-off to it gives exactly the sensed pairs."""

    def __init__(self, sensing_distance: float, skin: float):
        self.s_d = sensing_distance
        self.skin = skin
        self.ref = None
        self.pairs = None
        self.builds = 0

    def __call__(self, P: np.ndarray):
        if self.ref is None or float(np.max(np.einsum("ij,ij->i", P - self.ref, P - self.ref))) \
                > (0.5 * self.skin) ** 2:
            self.ref = P.copy()
            self.pairs = _candidate_pairs(P, self.s_d + self.skin, sort=False)
            self.builds += 1
        return self.pairs


def _descend(x, evaluate, max_iter, descent_rtol=None):
    """L-BFGS on Phi (gradient only) until ||grad Phi||_inf <= DESCENT_RTOL * force scale
    (of the current point).

    Far from a minimum the Hessian is indefinite and a Newton iteration, which costs a
    factorisation, is little better than a gradient step; L-BFGS steps cost one evaluation of
    the pair terms. Returns the point and the number of iterations.
    """
    cache: dict = {}

    def terms(z):
        key = z.tobytes()
        if cache.get("key") != key:
            cache["key"] = key
            cache["t"] = evaluate(z)
        return cache["t"]

    # The force scale of a random start (close pairs) is far above the equilibrium's, so the
    # target is re-set from the current point and L-BFGS restarted until it is met there.
    nit = 0
    for _round in range(DESCENT_ROUNDS):
        t = terms(x)
        gtol = (DESCENT_RTOL if descent_rtol is None else descent_rtol) * t.force_scale
        if float(np.max(np.abs(t.gradient), initial=0.0)) <= gtol or nit >= DESCENT_MAX_ITER:
            break
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = so.minimize(lambda z: terms(z).value, x, jac=lambda z: terms(z).gradient,
                              method="L-BFGS-B",
                              options={"gtol": gtol, "ftol": 0.0,
                                       "maxiter": DESCENT_MAX_ITER - nit, "maxcor": 20})
        nit += int(res.nit)
        if int(res.nit) == 0:
            break
        x = np.asarray(res.x, dtype=float)
    return x, nit


def _newton(x, evaluate, rtol, max_iter, step_cap, bail_tau=None):
    """Line-search Newton on Phi with a positive-definite shift; returns (x, accepted steps).

    Each iteration factors H + tau I by :func:`_cholesky`, trying tau = max(tau_prev / 10,
    NEWTON_TAU_FLOOR h) first (tau_prev itself when that needed a second try) and multiplying
    it by 10 (starting from NEWTON_TAU_START h, h = max |H_kk|) until the factorisation
    succeeds: at a minimum the shift is the floor,
    so the steps are Newton's and convergence is quadratic (up to the exact rotation zero mode,
    along which grad Phi has no component). The step is capped at ``step_cap`` per robot and
    then backtracked (Armijo) on Phi. Once the decrease of Phi drowns in its rounding
    (``PhiTerms.value_noise``), a step is accepted when ||grad Phi||_2 decreases and Phi rises
    by no more than that rounding, so the last digits of the residual are won too.
    Stops when ||grad Phi||_inf <= tolerance or no step is accepted, or (``bail_tau`` given)
    after NEWTON_BAIL_COUNT consecutive steps that needed tau > bail_tau h; returns
    (x, accepted steps, bailed).
    """
    t = evaluate(x)
    tau = 0.0
    failed_first = False
    accepted = 0
    big = 0
    for _ in range(max_iter):
        g = t.gradient
        if float(np.max(np.abs(g), initial=0.0)) <= t.tolerance(rtol):
            break
        H = t.hessian
        hdiag = H.diagonal() if sp.issparse(H) else np.diag(H)
        h = max(float(np.max(np.abs(hdiag), initial=0.0)), 1e-300)
        # Lower the last working shift only after it worked at the first try (else retry it):
        # a shift that keeps being needed then costs one factorisation per iteration, not two.
        tau = max(tau if failed_first else tau / 10.0, NEWTON_TAU_FLOOR * h)
        failed_first = False
        moved = False
        gnorm2 = float(g @ g)
        for _shift in range(NEWTON_MAX_SHIFTS):
            solve = _cholesky(H, tau)
            if solve is None:
                failed_first = True
                tau = max(10.0 * tau, NEWTON_TAU_START * h)
                continue
            p = -solve(g)
            biggest = float(np.max(np.hypot(p[0::2], p[1::2]), initial=0.0))
            if biggest > step_cap:
                p *= step_cap / biggest
            slope = float(g @ p)
            a = 1.0
            for _ls in range(NEWTON_MAX_BACKTRACKS):
                xn = x + a * p
                tn = evaluate(xn)
                armijo = tn.value <= t.value + NEWTON_ARMIJO * a * slope
                noise = t.value_noise + tn.value_noise
                flat = (tn.value <= t.value + noise and float(tn.gradient @ tn.gradient) < gnorm2)
                if math.isfinite(tn.value) and (armijo or flat):
                    moved = True
                    break
                a *= 0.5
            if moved:
                break
            tau = max(10.0 * tau, NEWTON_TAU_START * h)   # a shorter, more gradient-like step
        if not moved:
            break
        x, t = xn, tn
        accepted += 1
        big = big + 1 if bail_tau is not None and tau > bail_tau * h else 0
        if big >= NEWTON_BAIL_COUNT:
            return x, accepted, True
    return x, accepted, False


def _newton_polish(x, n, potential, alpha1, reference, tol, max_iter: int = 30, pairs=None,
                   backend=None):
    """Levenberg-Marquardt steps on the equations grad Phi = 0 (Jacobian: the Hessian).

    The trust-region methods accept steps by the decrease of Phi, which stalls once that
    decrease falls below the rounding of Phi itself (|Phi| ~ 1e3 has ulp ~ 1e-13); the residual
    ||grad Phi|| has no such floor, so the last digits are won here. Each step minimises
    ||H p + g||^2 + mu ||p||^2, which stays well posed on the very soft modes of collapsed
    clusters (eigenvalues down to 1e-8 of the largest) and on the exact symmetry modes.
    Returns the point and the number of accepted steps.
    """
    import scipy.sparse.linalg as spla

    t = phi_terms(x.reshape(n, 2), potential, alpha1, reference, pairs=pairs, backend=backend)
    g = t.gradient
    r2 = float(g @ g)
    mu = None
    accepted = 0
    for _ in range(max_iter):
        if float(np.max(np.abs(g))) <= tol:
            break
        H = t.hessian
        dense = not sp.issparse(H) and H.shape[0] <= DENSE_SPECTRUM_MAX
        if not dense:
            norm2 = (spla.norm(H, 1) if sp.issparse(H) else
                     float(np.max(np.sum(np.abs(H), 1)))) ** 2
        else:
            lam, V = sla.eigh(H, driver="evd")
            norm2 = float(np.max(lam ** 2))
        if mu is None:
            mu = 1e-10 * norm2
        if not dense:
            step = -spla.lsmr(spla.aslinearoperator(H), g, damp=math.sqrt(mu), atol=1e-15,
                              btol=1e-15, maxiter=LSMR_MAXITER)[0]
        else:
            step = -V @ ((lam / (lam ** 2 + mu)) * (V.T @ g))
        xn = x + step
        tn = phi_terms(xn.reshape(n, 2), potential, alpha1, reference, pairs=pairs,
                       backend=backend)
        gn = tn.gradient
        rn2 = float(gn @ gn)
        if rn2 < r2:
            x, t, g, r2 = xn, tn, gn, rn2
            mu = max(mu * 0.1, 1e-16 * norm2)
            accepted += 1
        else:
            mu *= 100.0
            if mu > 1e6 * norm2:
                break
    return x, accepted


# ----------------------------------------------------------------------------- statistics

@dataclass(frozen=True)
class SpacingStats:
    """Spacing of a configuration.

    Attributes
    ----------
    min_spacing : float
        Smallest pair distance (inf for one robot).
    nearest : ndarray, shape (N,)
        Each robot's nearest-neighbour distance.
    mean_nearest_spacing, median_nearest_spacing, max_nearest_spacing : float
    radius : float
        Largest distance of a robot from the centroid.
    """

    min_spacing: float
    nearest: np.ndarray
    mean_nearest_spacing: float
    median_nearest_spacing: float
    max_nearest_spacing: float
    radius: float

    def to_dict(self) -> dict:
        return {"min_spacing": self.min_spacing,
                "mean_nearest_spacing": self.mean_nearest_spacing,
                "median_nearest_spacing": self.median_nearest_spacing,
                "max_nearest_spacing": self.max_nearest_spacing,
                "radius": self.radius}


def spacing_stats(P) -> SpacingStats:
    """Minimum pair distance and nearest-neighbour statistics of positions ``P`` (N, 2)."""
    P = np.asarray(P, dtype=float)
    n = P.shape[0]
    radius = float(np.max(np.linalg.norm(P - P.mean(axis=0), axis=1))) if n else 0.0
    if n < 2:
        return SpacingStats(math.inf, np.full(n, math.inf), math.inf, math.inf, math.inf, radius)
    dist, _ = cKDTree(P).query(P, k=2)
    nearest = dist[:, 1]
    return SpacingStats(float(nearest.min()), nearest, float(nearest.mean()),
                        float(np.median(nearest)), float(nearest.max()), radius)


class SpectrumUndetermined(RuntimeError):
    """The sparse spectrum could not prove the sign of the Hessian's eigenvalues."""


@dataclass(frozen=True)
class Spectrum:
    """Inertia of the Hessian of Phi at an equilibrium.

    Attributes
    ----------
    negative, zero, positive : int
        Eigenvalue counts after projection (zero: |lambda| <= ZERO_EIG_RTOL * max|lambda|).
    projected : int
        Symmetry modes projected out first: 1 with the pull (rotation about P_r), 3 (two
        translations, one rotation) in the pure-potential limit; see :func:`symmetry_modes`.
    symmetry_residual : float
        max ||H t|| over the unit symmetry modes t (0 when none): evidence that they are zero
        modes of the unprojected Hessian.
    min_eigenvalue, max_eigenvalue : float
        Of the projected Hessian.
    eigenvalues : ndarray or None
        The whole projected spectrum when computed densely.
    method : str
    """

    negative: int
    zero: int
    positive: int
    projected: int
    symmetry_residual: float
    min_eigenvalue: float
    max_eigenvalue: float
    eigenvalues: np.ndarray | None
    method: str

    @property
    def stable(self) -> bool:
        """A strict local minimum modulo the projected symmetries."""
        return self.negative == 0 and self.zero == 0

    def to_dict(self) -> dict:
        return {"negative": self.negative, "zero": self.zero, "positive": self.positive,
                "projected_symmetry_modes": self.projected,
                "symmetry_residual": self.symmetry_residual,
                "min_eigenvalue": self.min_eigenvalue, "max_eigenvalue": self.max_eigenvalue,
                "method": self.method}


def symmetry_modes(P, alpha1: float = math.inf, reference=(0.0, 0.0)) -> np.ndarray:
    """Orthonormal (2N, k) basis of the exact symmetries of Phi at ``P``.

    Pure-potential limit (``alpha1 = inf``): the translations in x and y and the rotation about
    the centroid (k = 3). With the pull |P_i - P_r|^2/(2 alpha1), which is isotropic about P_r,
    Phi stays invariant under rotation about P_r (k = 1). A mode that vanishes at ``P`` (every
    robot on the rotation centre) is dropped.
    """
    P = np.asarray(P, dtype=float)
    n = P.shape[0]
    if math.isinf(alpha1):
        c = P - P.mean(axis=0)
        cols = [np.tile([1.0, 0.0], n), np.tile([0.0, 1.0], n)]
    else:
        c = P - np.asarray(reference, dtype=float).reshape(1, 2)
        cols = []
    rot = np.column_stack([-c[:, 1], c[:, 0]]).ravel()
    scale = max(1.0, float(np.max(np.abs(P)))) if n else 1.0
    if np.linalg.norm(rot) > 1e-9 * scale:
        cols.append(rot)
    if not cols:
        return np.zeros((2 * n, 0))
    Q, _ = np.linalg.qr(np.column_stack(cols))
    return Q


@_blas.limited()
def hessian_spectrum(P, potential, alpha1: float = math.inf, reference=(0.0, 0.0), *,
                     backend: str | None = None) -> Spectrum:
    """Negative / zero / positive eigenvalue counts of the Hessian of Phi at ``P``.

    Phi's exact symmetries give zero modes of the Hessian at every equilibrium: in the
    pure-potential limit (``alpha1 = inf``) the two translations and the rotation (three modes);
    with the pull the rotation about P_r (one mode: the pull is isotropic about P_r, so even
    with alpha1 finite one zero mode remains). They are projected out (H restricted to their
    orthogonal complement) before counting, and ``symmetry_residual`` reports how nearly they
    are zero modes. Any further zero eigenvalue counts as not stable.
    """
    P = np.asarray(P, dtype=float)
    n = P.shape[0]
    t = phi_terms(P, potential, alpha1, reference, sparse=2 * n > DENSE_SPECTRUM_MAX,
                  backend=backend)
    H = t.hessian
    Q = symmetry_modes(P, alpha1, reference) if n >= 2 else np.zeros((2 * n, 0))
    k = Q.shape[1]
    HQ = H @ Q if k else np.zeros((2 * n, 0))
    sym_res = float(np.max(np.linalg.norm(HQ, axis=0))) if k else 0.0
    if 2 * n <= DENSE_SPECTRUM_MAX:
        Hd = H.toarray() if sp.issparse(H) else np.asarray(H)
        if k:
            # P H P + sigma Q Q^T, P = I - Q Q^T: the symmetry modes move to sigma, above every
            # other eigenvalue (sigma exceeds the Gershgorin bound of P H P), and are dropped.
            QtHQ = Q.T @ HQ
            PHP = Hd - Q @ HQ.T - HQ @ Q.T + Q @ QtHQ @ Q.T
            sigma = 1.0 + 2.0 * float(np.max(np.sum(np.abs(PHP), axis=1)))
            ev = sla.eigvalsh(PHP + sigma * (Q @ Q.T), driver="evd")[:-k]
        else:
            ev = sla.eigvalsh(Hd, driver="evd")
        method = "dense eigvalsh"
        scale = float(np.max(np.abs(ev))) if ev.size else 1.0
        zero_tol = ZERO_EIG_RTOL * max(scale, 1e-300)
        neg = int(np.sum(ev < -zero_tol))
        zero = int(np.sum(np.abs(ev) <= zero_tol))
        pos = int(np.sum(ev > zero_tol))
        return Spectrum(neg, zero, pos, k, sym_res, float(ev.min()), float(ev.max()), ev, method)
    # Large N: Lanczos for the largest eigenvalue of the (implicitly projected) Hessian and
    # shift-invert Lanczos for the ones nearest zero; the count of negative eigenvalues is then
    # proved by an LDL^T factorisation (Sylvester's inertia), since shift-invert only sees the
    # eigenvalues nearest its shift.
    import scipy.sparse.linalg as spla

    def mv(v):
        if k:
            v = v - Q @ (Q.T @ v)
        w = H @ v
        if k:
            w = w - Q @ (Q.T @ w)
        return w

    op = spla.LinearOperator((2 * n, 2 * n), matvec=mv, dtype=float)
    lmax = float(spla.eigsh(op, k=1, which="LA", return_eigenvectors=False, tol=1e-10,
                            maxiter=LANCZOS_MAXITER)[0])
    Hs = sp.csc_matrix(H)
    tau = ZERO_EIG_RTOL * abs(lmax)
    m = min(6 + k, 2 * n - 2)
    vals, vecs = spla.eigsh(Hs, k=m, sigma=-tau, which="LM", tol=1e-10,
                            maxiter=LANCZOS_MAXITER)
    if k:   # drop the symmetry modes: the eigenvectors lying most in span(Q)
        overlap = np.linalg.norm(Q.T @ vecs, axis=0)
        vals = vals[np.argsort(overlap)[:m - k]]
    low = np.sort(vals)
    zero_tol = ZERO_EIG_RTOL * max(abs(lmax), abs(low[0]))
    neg = int(np.sum(low < -zero_tol))
    zero = int(np.sum(np.abs(low) <= zero_tol))
    if neg == 0 and _cholesky(Hs, zero_tol) is None:
        raise SpectrumUndetermined(
            f"no negative eigenvalue near 0, but H + {zero_tol:.3g} I has no positive LDL^T "
            "factorisation: the inertia is not proved")
    pos = 2 * n - k - neg - zero
    return Spectrum(neg, zero, pos, k, sym_res, float(low[0]), lmax, None,
                    "Lanczos (largest) + shift-invert (nearest 0) + LDL^T inertia; zero and "
                    "negative counts exact only when fewer than 6 lie near 0")


@dataclass(frozen=True)
class CutoffPair:
    """A pair within :data:`CUTOFF_BAND` of s_d: Phi jumps by ``energy_jump`` and the force by
    ``force_jump`` when it crosses the cut-off."""

    i: int
    j: int
    distance: float
    sensed: bool
    force_jump: float
    energy_jump: float

    def to_dict(self) -> dict:
        return {"i": self.i, "j": self.j, "distance": self.distance, "sensed": self.sensed,
                "force_jump": self.force_jump, "energy_jump": self.energy_jump}


def cutoff_pairs(P, potential, band: float = CUTOFF_BAND, *,
                 backend: str | None = None) -> list[CutoffPair]:
    """Pairs whose distance is within ``band * s_d`` of the sensing distance s_d.

    There the cut-off makes Phi discontinuous: crossing s_d switches the pair's force
    |f(d)| (eq. 7) on or off. Empty when s_d is infinite.
    """
    s_d = potential.sensing_distance
    P = np.asarray(P, dtype=float)
    if not math.isfinite(s_d) or P.shape[0] < 2:
        return []
    pairs = cKDTree(P).query_pairs(s_d * (1 + band), output_type="ndarray")
    if pairs.size == 0:
        return []
    d = P[pairs[:, 0]] - P[pairs[:, 1]]
    r = np.linalg.norm(d, axis=1)
    near = np.abs(r - s_d) <= band * s_d
    pairs, d, r = pairs[near], d[near], r[near]
    u, f, _ = _eval_pairs(d, num.theta(potential), backend)
    fj = np.linalg.norm(f, axis=1)
    return [CutoffPair(int(a), int(b), float(rr), bool(rr < s_d), float(ff), float(abs(uu)))
            for (a, b), rr, ff, uu in zip(pairs, r, fj, u)]


# ----------------------------------------------------------------------------- equilibrium

def _reference_spacing(potential) -> float:
    from ..pair import closed_form_spacing

    r = closed_form_spacing(potential)
    return r if r is not None else math.sqrt(min(potential.l_a, potential.l_r))


def _hex_lattice(n: int, spacing: float) -> np.ndarray:
    m = int(math.ceil(math.sqrt(n))) + 3
    a, b = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    pts = np.column_stack([(a + 0.5 * b).ravel(), (b * math.sqrt(3) / 2).ravel()]) * spacing
    order = np.argsort(np.einsum("ij,ij->i", pts, pts), kind="stable")
    return pts[order[:n]]


def initial_configurations(n: int, potential, n_starts: int, seed: int,
                           reference=(0.0, 0.0)) -> list[np.ndarray]:
    """Seeded starts for the multi-start search: a jittered hexagonal patch at the pair spacing
    r*, then uniform random discs whose radius gives about the same density.

    Every start is compact (disc radius ~ r* sqrt(N)/2 with r* < s_d when the pair is sensed),
    so no robot starts isolated outside every neighbour's sensing range.
    """
    rng = np.random.default_rng(seed)
    s0 = min(_reference_spacing(potential), 0.9 * potential.sensing_distance)
    pr = np.asarray(reference, dtype=float)
    starts = [pr + _hex_lattice(n, s0) + 0.01 * s0 * rng.standard_normal((n, 2))]
    radius = 0.5 * s0 * math.sqrt(max(n, 2))
    for _ in range(n_starts - 1):
        rad = radius * np.sqrt(rng.uniform(size=n))
        ang = rng.uniform(0, 2 * math.pi, size=n)
        starts.append(pr + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
    return starts


@dataclass(frozen=True)
class Equilibrium:
    """The best local minimum of Phi found by the multi-start search, with its evidence.

    Attributes
    ----------
    status : str
        :data:`CONVERGED` or :data:`NOT_CONVERGED` (no start reached ||grad Phi|| <= tol).
    message : str
    n_robots : int
    alpha1 : float
        inf in the pure-potential limit.
    sensing_distance : float
    positions : ndarray, shape (N, 2)
    phi : float
    residual : float
        ||grad Phi||_inf at ``positions``.
    tolerance : float
        The residual required for :data:`CONVERGED` (GRAD_RTOL * force scale).
    spacing : SpacingStats
    spectrum : Spectrum or None
    stable : bool
        Strict local minimum (modulo projected symmetries).
    cutoff : list[CutoffPair]
    starts : list[dict]
        phi, residual, status of every start (evidence of how many minima were seen).
    distinct_minima : int
        Number of distinct converged Phi values (relative gap > 1e-9).
    wall_time_s : float
    """

    status: str
    message: str
    n_robots: int
    alpha1: float
    sensing_distance: float
    positions: np.ndarray
    phi: float
    residual: float
    tolerance: float
    spacing: SpacingStats
    spectrum: Spectrum | None
    stable: bool
    cutoff: list[CutoffPair] = field(default_factory=list)
    starts: list[dict] = field(default_factory=list)
    distinct_minima: int = 0
    wall_time_s: float = 0.0

    @property
    def success(self) -> bool:
        return self.status == CONVERGED

    def to_dict(self) -> dict:
        return {
            "status": self.status, "message": self.message, "n_robots": self.n_robots,
            "alpha1": self.alpha1, "sensing_distance": self.sensing_distance,
            "phi": self.phi, "residual": self.residual,
            "tolerance": self.tolerance, **self.spacing.to_dict(),
            "stable": self.stable,
            "spectrum": self.spectrum.to_dict() if self.spectrum else None,
            "cutoff_pairs": len(self.cutoff),
            "max_cutoff_force_jump": max((c.force_jump for c in self.cutoff), default=0.0),
            "starts": self.starts, "distinct_minima": self.distinct_minima,
            "wall_time_s": self.wall_time_s,
        }


def _negatives(P, potential, alpha1, reference, backend) -> int | None:
    """Negative Hessian eigenvalues at ``P`` (None when the spectrum is undetermined)."""
    try:
        return hessian_spectrum(P, potential, alpha1, reference, backend=backend).negative
    except (ArpackNoConvergence, SpectrumUndetermined):
        return None


@_blas.limited()
def solve_equilibrium(potential, n_robots: int, alpha1: float = math.inf,
                      reference=(0.0, 0.0), *, seed: int = 0, n_starts: int | None = None,
                      starts: list | None = None, spectrum: bool = True,
                      rtol: float = GRAD_RTOL, max_escapes: int = 3,
                      method: str | None = None, backend: str | None = None) -> Equilibrium:
    """Equilibrium of (eq. 10) for ``n_robots`` robots: the lowest local minimum of Phi found.

    Parameters
    ----------
    potential : PotentialParams
        ``sensing_distance = inf`` removes the cut-off.
    n_robots : int
    alpha1 : float
        Formation gain (eq. 10); ``math.inf`` for the pure-potential limit.
    reference : (2,)
        Fixed reference point P_r.
    seed : int
        Seed of the random starts.
    n_starts : int or None
        Number of starts (default SMALL_N_STARTS = 16 up to N = SMALL_N = 50, 4 up to 100, 2
        up to 400, then 1).
    starts : list of (N, 2) arrays, optional
        Explicit starts instead of generated ones.
    spectrum : bool
        Compute the Hessian spectrum (and judge stability) at the result.
    rtol : float
        Convergence tolerance on ||grad Phi||_inf relative to the force scale.
    max_escapes : int
        If the best point is a saddle, push it along the most negative eigenvector and
        minimise again, at most this many times.
    method, backend
        Local solver and pair-term backend, see :func:`minimize_phi` (defaults: Newton on
        C generated by CasADi).

    Returns
    -------
    Equilibrium

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> eq = solve_equilibrium(DEFAULT.potential, 2, alpha1=0.5)
    >>> eq.status, round(eq.spacing.min_spacing, 6)  # root of A(s) = 1/(4 alpha1)
    ('converged', 0.450292)
    """
    t0 = time.perf_counter()
    if n_starts is None:
        # small swarms have several stable formations (the Fig. 5 set at N = 24: 4 starts all
        # find the safe one, 8 also find one with robots 0.099 apart); they cost little
        n_starts = (SMALL_N_STARTS if n_robots <= SMALL_N else
                    4 if n_robots <= 100 else (2 if n_robots <= 400 else 1))
    if starts is None:
        starts = initial_configurations(n_robots, potential, n_starts, seed, reference)
    results = [minimize_phi(s, potential, alpha1, reference, rtol=rtol, method=method,
                            backend=backend) for s in starts]
    records = [{"phi": r.phi, "residual": r.residual, "status": r.status,
                "iterations": r.iterations, "method": r.method,
                "min_spacing": spacing_stats(r.positions).min_spacing if n_robots >= 2 else None,
                # is this start's end point a minimum the swarm can rest in? (small N only)
                "negative_eigenvalues": (_negatives(r.positions, potential, alpha1, reference,
                                                    backend)
                                         if spectrum and r.success and n_robots <= SMALL_N
                                         else None)}
               for r in results]
    good = [r for r in results if r.success]
    phis = sorted(r.phi for r in good)
    distinct = sum(1 for a, b in zip([None] + phis[:-1], phis)
                   if a is None or abs(b - a) > 1e-9 * max(1.0, abs(b)))
    best = min(good, key=lambda r: r.phi) if good else min(results, key=lambda r: r.residual)
    spec = None
    spectrum_note = ""
    if spectrum and best.success:
        try:
            spec = hessian_spectrum(best.positions, potential, alpha1, reference,
                                    backend=backend)
        except ArpackNoConvergence:
            spectrum_note = (f"; the Hessian spectrum (Lanczos, {2 * n_robots} unknowns) did not "
                             f"converge in {LANCZOS_MAXITER} restarts")
        except SpectrumUndetermined as exc:
            spectrum_note = f"; the Hessian spectrum is undetermined: {exc}"
    escapes = 0
    while spec is not None and spec.negative > 0 and escapes < max_escapes and spec.eigenvalues is not None:
        escapes += 1
        t = phi_terms(best.positions, potential, alpha1, reference, sparse=False,
                      backend=backend)
        w, V = sla.eigh(t.hessian, driver="evd")
        v = V[:, 0].reshape(-1, 2)
        step = 0.05 * _reference_spacing(potential) / max(np.max(np.abs(v)), 1e-300)
        cand = [minimize_phi(best.positions + sgn * step * v, potential, alpha1, reference,
                             rtol=rtol, method=method, backend=backend) for sgn in (1.0, -1.0)]
        cand = [c for c in cand if c.success and c.phi < best.phi]
        records.extend({"phi": c.phi, "residual": c.residual, "status": c.status,
                        "iterations": c.iterations, "method": c.method + " (saddle escape)",
                        "min_spacing": spacing_stats(c.positions).min_spacing}
                       for c in cand)
        if not cand:
            break
        best = min(cand, key=lambda r: r.phi)
        spec = hessian_spectrum(best.positions, potential, alpha1, reference, backend=backend)
    stats = spacing_stats(best.positions)
    stable = bool(spec is not None and spec.stable)
    if best.success:
        msg = (f"best of {len(records)} local minimisations: Phi = {best.phi:.12g}, "
               f"{best.message}{spectrum_note}")
    else:
        msg = f"no start converged; best residual: {best.message}"
    return Equilibrium(
        status=best.status, message=msg, n_robots=n_robots, alpha1=alpha1,
        sensing_distance=potential.sensing_distance, positions=best.positions, phi=best.phi,
        residual=best.residual, tolerance=best.tolerance, spacing=stats, spectrum=spec, stable=stable,
        cutoff=cutoff_pairs(best.positions, potential, backend=backend), starts=records,
        distinct_minima=distinct, wall_time_s=time.perf_counter() - t0)
