"""The coupled formation loop: a small-gain condition and bound, and the horizon bound d(T).

Small gain (proofs/tracking.md s. 7). With P_d,i = P_r + alpha1 F_i (eq. 10, no obstacle term)

    dP_d,i/dt = dP_r/dt + alpha1 sum_j J(P_i - P_j) (dP_i/dt - dP_j/dt),

J the pair-force Jacobian (CasADi, :func:`cno_analysis.model.symbolic.pair_force`). The robot
speed is |v_i| = gamma rho_i |cos dphi_i| <= gamma rho_i. With L = sup_r ||J|| over sensed
distances and at most n_nb neighbours,

    |dP_d,i/dt| <= W + 2 alpha1 L n_nb gamma max_j rho_j.

The single-robot loop has the certified asymptotic gain kappa = d / W from |dP_d/dt| to
lim sup rho (exact feed-forward: 1 / gamma; otherwise the SOS d, which is linear in W by the
scaling rho -> lam rho, u -> lam u of the error dynamics). So with loop gain
g = 2 alpha1 L n_nb gamma kappa < 1, lim sup rho_i <= kappa W / (1 - g) (asymptotic small-gain
theorem). Assumptions: each loop is ISS (proved by the certificate), no obstacle term, the
neighbour sets are eventually constant (the cut-off at s_d makes F_i jump, which no velocity
bound covers), the law's feed-forward uses the true dP_d/dt, and solutions exist for all t.

Horizon bound. For P_r = (t, sin t^2) (Fig. 4) |dP_r/dt| = sqrt(1 + 4 t^2 cos^2 t^2) is
unbounded, so only a bound on [0, T] exists: with W(T) = max_{t <= T} |dP_r/dt|, a single robot
(or the leader) with exact feed-forward satisfies rho' <= -gamma cos^2(dphi) rho + W(T), hence
for t >= t0 (when |dphi| <= th0, which happens by t0 = ln(|dphi(0)| / th0) / k)

    rho(t) <= W(T) / (gamma cos^2 th0) + max(rho(t0) - W(T)/(gamma cos^2 th0), 0) e^{-gamma cos^2 th0 (t - t0)},

and d(T) = W(T) / gamma is its limit th0 -> 0, t -> T large.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model import numeric as num

__all__ = ["SmallGain", "pair_jacobian_bound", "small_gain", "chirp_speed_bound",
           "horizon_bound", "horizon_envelope"]


def pair_jacobian_bound(potential, n_grid: int = 20001) -> tuple[float, float]:
    """L = sup over sensed distances 0 < r < s_d of the spectral norm of the pair-force
    Jacobian (CasADi), on a grid along a ray (the norm depends on r only); returns (L, r_at).

    The grid spacing is <= sqrt(min(l_a, l_r)) / 2000, fine against the Gaussians' scale.
    """
    r_max = min(potential.sensing_distance, 10.0 * math.sqrt(max(potential.l_a, potential.l_r)))
    r = np.linspace(0.0, r_max, n_grid)
    d = np.column_stack([r, np.zeros_like(r)])
    _, jac = num.pair_force_batch(d, potential)
    if np.all(jac[:, 0, 1] == 0.0) and np.all(jac[:, 1, 0] == 0.0) and np.isfinite(jac).all():
        # along the x axis J = u''-type radial term and u'/r on the diagonal, nothing off it
        # (d_y = 0 exactly): the spectral norm of a diagonal matrix is its largest |entry|,
        # exactly (an SVD would compute the same value to an ulp)
        norms = np.maximum(np.abs(jac[:, 0, 0]), np.abs(jac[:, 1, 1]))
        i = int(np.argmax(norms))
        return float(norms[i]), float(r[i])
    i = _argmax_spectral_norm(jac)
    return float(np.linalg.norm(jac[i], ord=2)), float(r[i])


#: Relative margin of the pre-selection below: its closed-form estimate of each spectral norm
#: is within ~2e-8 of it (rounding of the discriminant), so no matrix it discards can hold
#: the largest computed spectral norm.
_ESTIMATE_MARGIN = 1e-6


def _argmax_spectral_norm(jac: np.ndarray) -> int:
    """First index of the largest spectral norm of the 2 x 2 matrices ``jac``, the index of
    ``np.argmax(np.linalg.norm(jac, ord=2, axis=(1, 2)))``, with SVDs only where it can lie.

    The closed form |A|_2^2 = (F^2 + sqrt(F^4 - 4 det^2)) / 2 (F the Frobenius norm), on the
    matrices scaled to entries <= 1, estimates each norm to ~2e-8 relative (or from below,
    where the scaled entries underflow, which only happens far below the largest norm). Only
    the matrices whose estimate is within :data:`_ESTIMATE_MARGIN` of the largest are passed to
    the SVD, one LAPACK call per matrix as the whole batch would make, so the index and the
    norm are the full computation's, bit for bit.
    """
    scale = float(np.max(np.abs(jac))) if jac.size else 0.0
    if not (math.isfinite(scale) and scale > 0):   # NaN / inf / all zero: numpy decides
        return int(np.argmax(np.linalg.norm(jac, ord=2, axis=(1, 2))))
    a = jac / scale
    f2 = np.einsum("kij,kij->k", a, a)
    det = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    est = np.sqrt(0.5 * (f2 + np.sqrt(np.maximum(f2 * f2 - 4.0 * det * det, 0.0))))
    keep = np.nonzero(est >= np.max(est) * (1.0 - _ESTIMATE_MARGIN))[0]
    norms = np.linalg.norm(jac[keep], ord=2, axis=(1, 2))
    return int(keep[int(np.argmax(norms))])


@dataclass(frozen=True)
class SmallGain:
    """Small-gain condition of the coupled formation loop.

    ``holds`` iff ``loop_gain`` < 1; then ``d`` = kappa W / (1 - loop_gain) bounds
    lim sup rho_i for every robot. ``assumptions`` lists what the argument needs.
    """

    L: float
    r_at: float
    n_neighbours: int
    kappa: float
    loop_gain: float
    holds: bool
    d: float | None
    assumptions: tuple

    def to_dict(self) -> dict:
        return {"L": self.L, "r_at": self.r_at, "n_neighbours": self.n_neighbours,
                "kappa": self.kappa, "loop_gain": self.loop_gain, "holds": self.holds,
                "d": self.d, "assumptions": list(self.assumptions)}


ASSUMPTIONS = (
    "each robot's tracking loop is ISS with asymptotic gain kappa (the certificate)",
    "no obstacle term (s_oi = 0)",
    "neighbour sets eventually constant (no crossing of the sensing distance)",
    "feed-forward uses the true dP_d/dt, including the formation term",
)


def small_gain(params, kappa: float, n_neighbours: int | None = None) -> SmallGain:
    """Evaluate the small-gain condition for ``params`` and tracking gain ``kappa = d / W``.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> sg = small_gain(DEFAULT, 1 / DEFAULT.tracking.gamma)
    >>> round(sg.L, 6), sg.holds           # |u''(0)| = 2 c_r / l_r - 2 c_a / l_a = 18
    (18.0, False)
    """
    L, r_at = pair_jacobian_bound(params.potential)
    n_nb = params.formation.n_robots - 1 if n_neighbours is None else n_neighbours
    g = 2.0 * params.formation.alpha1 * L * n_nb * params.tracking.gamma * kappa
    W = params.reference.max_speed
    holds = g < 1.0
    return SmallGain(L, r_at, n_nb, kappa, g, holds, kappa * W / (1 - g) if holds else None,
                     ASSUMPTIONS)


def chirp_speed_bound(T: float) -> float:
    """W(T) = sqrt(1 + 4 T^2) >= max over [0, T] of |d/dt (t, sin t^2)| = sqrt(1 + 4 t^2 cos^2 t^2)
    (equality is approached: cos^2 t^2 = 1 at t^2 = n pi, n pi <= T^2)."""
    return math.sqrt(1.0 + 4.0 * T * T)


def horizon_bound(T: float, gamma: float) -> float:
    """d(T) = W(T) / gamma for the Fig. 4 reference (exact feed-forward, asymptotic form)."""
    return chirp_speed_bound(T) / gamma


def horizon_envelope(t, rho_t0: float, t0: float, T: float, gamma: float,
                     th0: float) -> np.ndarray:
    """The rigorous envelope of the module docstring for t in [t0, T]."""
    a = gamma * math.cos(th0) ** 2
    W = math.sqrt(1 + 4 * T * T)
    t = np.asarray(t, dtype=float)
    return W / a + max(rho_t0 - W / a, 0.0) * np.exp(-a * (t - t0))
