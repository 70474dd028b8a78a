"""Inertia of the Hessian of Phi at an equilibrium: dense eigvalsh, shift-invert Lanczos, LDL^T.

The symmetry modes of Phi (rotation about P_r; translations too when alpha1 = inf) are
projected out first (``proofs/formation.md`` s. 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
import scipy.linalg as sla
import scipy.sparse as sp

from ..params import PotentialParams, require_section
from .. import _blas
from .phi import phi_terms

__all__ = ["ZERO_EIG_RTOL", "DENSE_SPECTRUM_MAX", "LANCZOS_MAXITER", "SpectrumUndetermined",
           "Spectrum", "symmetry_modes", "hessian_spectrum", "cholesky_solver"]

#: A Hessian eigenvalue is "zero" when |lambda| <= ZERO_EIG_RTOL * max|lambda| (above rounding).
ZERO_EIG_RTOL = 1e-9
#: Above this many unknowns the spectrum is sparse Lanczos (slow on clustered spectra: a fallback).
DENSE_SPECTRUM_MAX = 4400
#: ARPACK restarts allowed per Lanczos call; past them the spectrum is reported unknown.
LANCZOS_MAXITER = 300

#: Up to this many unknowns the Newton systems are factored densely (LAPACK beats SuperLU there).
DENSE_FACTOR_MAX = 3000


def cholesky_solver(H, tau: float):
    """Factor H + tau I if it is positive definite; return a solver ``b -> (H + tau I)^-1 b``
    or None.

    Dense: LAPACK Cholesky (dpotrf). Sparse: SuperLU with diagonal pivots only (threshold 0)
    on a symmetric ordering, so L U = L D L^T and H + tau I is positive definite iff every
    pivot is positive (Sylvester's law of inertia); a zero or off-diagonal pivot counts as
    failure, and so does a shift or a matrix that is not finite (an overflowed Hessian has no
    factorisation to trust, and inf - inf would be computed and warned about).
    """
    if not math.isfinite(tau):
        return None
    if sp.issparse(H) and H.shape[0] <= DENSE_FACTOR_MAX:
        H = H.toarray()
    if sp.issparse(H):
        import scipy.sparse.linalg as spla

        A = (H + tau * sp.identity(H.shape[0], format="csr")).tocsc()
        if not np.all(np.isfinite(A.data)):
            return None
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
    if not np.all(np.isfinite(A)):
        return None
    A.flat[::A.shape[0] + 1] += tau
    c, info = sla.lapack.dpotrf(A, lower=False, clean=False, overwrite_a=True)
    if info != 0:
        return None
    return lambda b: sla.lapack.dpotrs(c, b, lower=False)[0]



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
def hessian_spectrum(P: ArrayLike, potential: PotentialParams, alpha1: float = math.inf,
                     reference: ArrayLike = (0.0, 0.0), *,
                     backend: str | None = None) -> Spectrum:
    """Negative / zero / positive eigenvalue counts of the Hessian of Phi at ``P``.

    Phi's exact symmetries give zero modes of the Hessian at every equilibrium: in the
    pure-potential limit (``alpha1 = inf``) the two translations and the rotation (three modes);
    with the pull the rotation about P_r (one mode: the pull is isotropic about P_r, so even
    with alpha1 finite one zero mode remains). They are projected out (H restricted to their
    orthogonal complement) before counting, and ``symmetry_residual`` reports how nearly they
    are zero modes. Any further zero eigenvalue counts as not stable.

    Parameters
    ----------
    P : array_like, shape (N, 2)
        A rest point of Phi (grad Phi = 0 is the rest condition of eq. 10).
    potential : PotentialParams
        The ``[potential]`` section.
    alpha1 : float
        Formation gain of (eq. 10); ``math.inf``: no pull.
    reference : (2,)
        The fixed reference point P_r.
    backend : {"compiled", "casadi"} or None
        Pair terms, see :func:`~.phi.phi_terms`.

    Returns
    -------
    Spectrum
        ``negative`` / ``zero`` / ``positive`` counts, ``min_eigenvalue``, ``method`` (dense
        ``eigh`` up to :data:`DENSE_SPECTRUM_MAX` coordinates, else shift-invert Lanczos).

    Raises
    ------
    SpectrumUndetermined
        The sparse method could not prove the sign of the smallest eigenvalues, or the Hessian
        is not finite (its entries overflowed).
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> from cno_analysis.formation import solve_equilibrium
    >>> eq = solve_equilibrium(DEFAULT.potential, 3, alpha1=0.5)
    >>> s = hessian_spectrum(eq.positions, DEFAULT.potential, 0.5)
    >>> s.negative, s.zero, s.positive, s.projected     # a stable triangle; its rotation
    (0, 0, 5, 1)
    """
    require_section(potential, "potential")
    P = np.asarray(P, dtype=float)
    n = P.shape[0]
    t = phi_terms(P, potential, alpha1, reference, sparse=2 * n > DENSE_SPECTRUM_MAX,
                  backend=backend)
    H = t.hessian
    if not np.all(np.isfinite(H.data if sp.issparse(H) else H)):
        # an overflowed entry (c/l^2 past 1e308) leaves no inertia to compute
        raise SpectrumUndetermined("the Hessian of Phi is not finite in floating point")
    Q = symmetry_modes(P, alpha1, reference) if n >= 2 else np.zeros((2 * n, 0))
    k = Q.shape[1]
    HQ = H @ Q if k else np.zeros((2 * n, 0))
    with np.errstate(over="ignore"):   # c_a = 1e300: the residual is inf, judged as not zero
        sym_res = float(np.max(np.linalg.norm(HQ, axis=0))) if k else 0.0
    if 2 * n <= DENSE_SPECTRUM_MAX:
        return _dense_inertia(H, Q, HQ, sym_res)
    return _lanczos_inertia(H, Q, sym_res)


def _dense_inertia(H, Q, HQ, sym_res: float) -> Spectrum:
    """Inertia of the projected Hessian by dense eigvalsh (``proofs/formation.md`` s. 3)."""
    n = H.shape[0] // 2
    k = Q.shape[1]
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
    # eigvalsh of the shifted matrix errs by ~2N eps sigma: with no force at all (robots
    # out of each other's range, no pull) every eigenvalue is that noise, not positive
    floor = 20.0 * n * np.finfo(float).eps * (sigma if k else 1.0)
    zero_tol = max(ZERO_EIG_RTOL * max(scale, 1e-300), floor)
    neg = int(np.sum(ev < -zero_tol))
    zero = int(np.sum(np.abs(ev) <= zero_tol))
    pos = int(np.sum(ev > zero_tol))
    return Spectrum(neg, zero, pos, k, sym_res, float(ev.min()), float(ev.max()), ev, method)


def _lanczos_inertia(H, Q, sym_res: float) -> Spectrum:
    """Inertia of the projected Hessian for large N: Lanczos, shift-invert, LDL^T.

    Lanczos gives the largest eigenvalue, shift-invert Lanczos the ones nearest zero, and an
    LDL^T factorisation proves the count of negative ones (Sylvester's law of inertia).
    """
    import scipy.sparse.linalg as spla

    n = H.shape[0] // 2
    k = Q.shape[1]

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
    if k:
        # Ritz values of the projected H on the Lanczos subspace without span(Q), as dense does.
        V = vecs - Q @ (Q.T @ vecs)
        U, sv, _ = np.linalg.svd(V, full_matrices=False)
        U = U[:, :m - k]
        HU = np.column_stack([mv(U[:, c]) for c in range(U.shape[1])])
        vals = sla.eigvalsh(U.T @ HU)
    low = np.sort(vals)
    zero_tol = ZERO_EIG_RTOL * max(abs(lmax), abs(low[0]))
    neg = int(np.sum(low < -zero_tol))
    zero = int(np.sum(np.abs(low) <= zero_tol))
    if neg == 0 and cholesky_solver(Hs, zero_tol) is None:
        raise SpectrumUndetermined(
            f"no negative eigenvalue near 0, but H + {zero_tol:.3g} I has no positive LDL^T "
            "factorisation: the inertia is not proved")
    pos = 2 * n - k - neg - zero
    return Spectrum(neg, zero, pos, k, sym_res, float(low[0]), lmax, None,
                    "Lanczos (largest) + shift-invert (nearest 0) + LDL^T inertia; zero and "
                    "negative counts exact only when fewer than 6 lie near 0")
