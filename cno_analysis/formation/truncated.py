"""H-stability of the pair potential with the sensing cut-off (``proofs/scalability.md``, "With
the sensing cut-off").

The controller sums the pair force of (eq. 7) over the neighbours within s_d only (eq. 6), so
the pair energy it descends is not u but

- the **continuous** potential w_c(r) = (u(r) - u(s_d)) 1{r < s_d}: its negative gradient is
  the cut-off force everywhere (``phi_continuous`` of the formation analysis, the energy the
  swarm decreases), hence the one that decides whether spacing collapses as N grows;
- the **truncated** potential w_t(r) = u(r) 1{r < s_d} (the same force, a jump at s_d),
  classified as well because it is the textbook object.

Both are ``w(r) = (u(r) - shift) 1{r < s_d}`` and are classified by :func:`classify` with
proofs that are exact up to a stated rounding margin (anything closer is ``undetermined``):

H-stable (E_N = 1/2 sum_{i != j} w >= -B N):
  1. w >= 0 on [0, s_d): u's only stationary points on (0, inf) are r* (closed form), so
     min u over [0, s_d] is at 0, at r* when it is an interior minimum, or at s_d; B = 0.
  2. a positive-definite minorant phi(r) = c_r e^{-r^2/l_r} - B_mu e^{-r^2/mu}, mu > l_r,
     B_mu = c_r l_r / mu (its 2-D Fourier transform pi c_r l_r (e^{-l_r k^2/4} - e^{-mu k^2/4})
     is >= 0), with phi <= w everywhere: for r >= s_d, phi <= 0 iff
     s_d^2 (1/l_r - 1/mu) >= ln(mu / l_r); for r < s_d, phi <= w iff
     g(t) = B_mu e^{-t/mu} - c_a e^{-t/l_a} - shift >= 0 on t = r^2 in [0, s_d^2], where g has
     one stationary point t_c (a minimum iff mu < l_a), so its ends and t_c decide. Then
     sum_{i,j} phi(x_i - x_j) >= 0 (Bochner) gives E_N >= -N phi(0)/2.
Catastrophic (a family whose energy per robot -> -inf):
  3. w(0) < 0: N robots on one point, energy N (N - 1) w(0) / 2;
  4. the integral of w over the plane is < 0 (closed form): a^2 S(a) -> integral as a -> 0 for
     the lattice sum S(a) = sum_{x in a Z^2} w(|x|) (a Riemann sum of a bounded w of compact
     support), so S(a) < 0 for some a, and k robots on every site of a large patch have energy
     per robot ~ k S(a) / 2 -> -inf;
  5. a cluster of stacks with sum_{i,j} w(x_i - x_j) < 0 (diagonal included): two stacks at
     r*, three at the corners of a triangle, the square and triangular lattices, on a scan of
     spacings; k robots on each point give energy ~ k^2 times that sum / 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model import numeric as num
from ..pair import closed_form_spacing

__all__ = ["CutoffClass", "classify", "SCALABLE", "CATASTROPHIC", "UNDETERMINED"]

SCALABLE = "scalable"
CATASTROPHIC = "catastrophic"
UNDETERMINED = "undetermined"

#: Sign tests' rounding margin relative to the terms compared (:func:`_margin`): u is exact to ulps.
SIGN_MARGIN = 1e-12
#: Candidate widths mu / l_r of the minorant (log-spaced; each one is checked exactly).
MINORANT_GRID = 4000
#: Lattice points a witness may evaluate (about 0.1 s of work).
WITNESS_MAX_POINTS = 2_000_000


@dataclass(frozen=True)
class CutoffClass:
    """The verdict on w = (u - shift) 1{r < s_d} and the proof behind it."""

    verdict: str
    reason: str
    shift: float
    #: B with E_N >= -B N (H-stable only)
    lower_bound_B: float | None
    #: the minorant's width mu (proof 2 only)
    minorant_mu: float | None
    #: the catastrophic family (proofs 3-5)
    witness: dict | None


def _u(r, p) -> np.ndarray:
    return num.radial(np.asarray(r, dtype=float), p)[0]


def _size(r, p) -> np.ndarray:
    """c_r e^{-r^2/l_r} + c_a e^{-r^2/l_a}: the size of the two terms whose difference is u(r),
    the scale of u's rounding error there."""
    with np.errstate(all="ignore"):   # r^2 = inf past 1e154: the terms are then 0
        r2 = np.square(np.asarray(r, dtype=float))
        return p.c_r * np.exp(-r2 / p.l_r) + p.c_a * np.exp(-r2 / p.l_a)


def _margin(r, p, continuous: bool) -> np.ndarray:
    """The rounding margin of w(r) = u(r) - shift (u(s_d) carries the error of its own terms)."""
    extra = _size([p.sensing_distance], p)[0] if continuous else 0.0
    return SIGN_MARGIN * (_size(r, p) + extra)


def _integral(p, shift: float) -> tuple[float, float]:
    """(integral of w over the plane, the scale of its terms), closed form:
    pi (c_r l_r (1 - e^{-s^2/l_r}) - c_a l_a (1 - e^{-s^2/l_a})) - shift pi s^2."""
    s2 = p.sensing_distance * p.sensing_distance   # inf past 1e154, not OverflowError
    with np.errstate(all="ignore"):
        rep = p.c_r * p.l_r * -math.expm1(-s2 / p.l_r)
        att = p.c_a * p.l_a * -math.expm1(-s2 / p.l_a)
        sh = shift * s2 if shift else 0.0
    return math.pi * ((rep - att) - sh), math.pi * (abs(rep) + abs(att) + abs(sh))


def _nonnegative(p, shift: float, continuous: bool) -> bool:
    """Proof 1: w >= 0 on [0, s_d)."""
    s = p.sensing_distance
    r_star = closed_form_spacing(p)
    points = [0.0]
    if r_star is not None and p.l_r < p.l_a and r_star < s:
        points.append(r_star)    # an interior minimum of u
    if not continuous:
        points.append(s)         # w_t -> u(s_d) from below s_d; for w_c it is 0 there
    vals = _u(points, p) - shift
    need = _margin(points, p, continuous)
    if not continuous:
        need[0] = 0.0   # u(0) = c_r - c_a is exact in floating point (Sterbenz): u(0) = 0 is >= 0
    return bool(np.all(np.isfinite(vals)) and np.all(vals >= need))


def _minorant(p, shift: float, continuous: bool) -> tuple[float, float] | None:
    """Proof 2: (mu, B) of a positive-definite minorant, the one with the smallest phi(0)."""
    s2 = p.sensing_distance * p.sensing_distance
    x = np.geomspace(1.0 + 1e-6, min(1e300, 1e6 * max(1.0, p.l_a / p.l_r)), MINORANT_GRID)
    x = np.unique(np.append(x, p.l_a / p.l_r))
    x = x[x > 1.0]
    with np.errstate(all="ignore"):
        mu = p.l_r * x
        B = p.c_r / x
        log_x = np.log(x)
        # r >= s_d: phi <= 0, i.e. s_d^2 (1/l_r - 1/mu) >= ln(mu/l_r), in the form s2/l_r (1 - 1/x)
        tail = (s2 / p.l_r) * (1.0 - 1.0 / x)
        ok = tail - log_x >= SIGN_MARGIN * (1.0 + tail + log_x)
        if continuous:
            # g(0) = B - c_a - shift; g(s_d^2) >= 0 is the tail condition itself (shift = u(s_d))
            extra = _size([p.sensing_distance], p)[0]
            ok &= B - p.c_a - shift >= SIGN_MARGIN * (B + p.c_a + extra)
            below = mu < p.l_a                      # then t_c is g's minimum
            rate = 1.0 / mu - 1.0 / p.l_a
            t_c = np.log(B * p.l_a / (mu * p.c_a)) / rate
            inside = below & (t_c > 0) & (t_c < s2)
            g_c = B * np.exp(-t_c / mu) - p.c_a * np.exp(-t_c / p.l_a) - shift
            size_c = B * np.exp(-t_c / mu) + p.c_a * np.exp(-t_c / p.l_a) + extra
            ok &= ~inside | (g_c >= SIGN_MARGIN * size_c)
        else:
            # shift = 0: g >= 0 iff ln(B/c_a) >= t (1/mu - 1/l_a), linear in t
            lhs = np.log(B / p.c_a)
            grow = s2 / mu - s2 / p.l_a
            need = np.where(mu < p.l_a, grow, 0.0)
            ok &= lhs - need >= SIGN_MARGIN * (1.0 + np.abs(lhs) + np.abs(need))
        ok &= np.isfinite(B) & np.isfinite(mu)
    if not np.any(ok):
        return None
    i = int(np.argmax(np.where(ok, B, -np.inf)))   # the largest B: the smallest phi(0)
    return float(mu[i]), float(B[i])


def _lattice_points(kind: str, a: float, reach: float) -> np.ndarray | None:
    """Lattice points x with |x| < reach (origin included), or None past the point budget."""
    m = reach / a
    if not math.isfinite(m) or (2 * m + 3) ** 2 > WITNESS_MAX_POINTS:
        return None
    m = int(math.ceil(m)) + 1
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    if kind == "square":
        x, y = i * a, j * a
    else:
        x, y = (i + 0.5 * j) * a, j * (math.sqrt(3.0) / 2.0) * a
    r = np.hypot(x.ravel(), y.ravel())
    return r[r < reach]


def _cluster_witness(p, shift: float) -> dict | None:
    """Proof 5: a cluster of stacks whose sum of w (diagonal included) is negative."""
    s = p.sensing_distance
    continuous = shift != 0.0

    def w(r):
        return _u(r, p) - shift

    def err(r):
        return _margin(r, p, continuous)

    w0 = float(w([0.0])[0])
    e0 = float(err([0.0])[0])
    r_star = closed_form_spacing(p)
    if r_star is not None and p.l_r < p.l_a and r_star < s:
        S = w0 + float(w([r_star])[0])
        if S < -(e0 + float(err([r_star])[0])):
            return {"kind": "two stacks of k robots at distance r*", "distance": r_star,
                    "cluster_sum_per_k2": 2 * S,
                    "energy": "k^2 (w(0) + w(r*)) + O(k) -> -inf per robot as k grows"}
    for a in s * np.geomspace(0.999, 0.01, 60):
        tri = 3 * w0 + 6 * float(w([a])[0])
        if tri < -(3 * e0 + 6 * float(err([a])[0])):
            return {"kind": "three stacks of k robots on an equilateral triangle",
                    "side": float(a), "cluster_sum_per_k2": tri,
                    "energy": "k^2 (3 w(0) + 6 w(a)) / 2 + O(k) -> -inf per robot"}
        for kind in ("triangular", "square"):
            r = _lattice_points(kind, float(a), s)
            if r is None:
                continue
            terms = w(r)
            S = float(np.sum(terms))
            if S < -float(np.sum(err(r))):
                return {"kind": f"k robots on every site of a large patch of the {kind} "
                                f"lattice", "lattice_spacing": float(a), "lattice_sum": S,
                        "energy_per_robot": "~ k S(a) / 2 - w(0) / 2 -> -inf as k grows"}
    return None


def classify(potential, *, continuous: bool) -> CutoffClass:
    """H-stability of (u - shift) 1{r < s_d}, shift = u(s_d) (``continuous``) or 0.

    Parameters
    ----------
    potential : PotentialParams
        A ``[potential]`` section with a finite ``sensing_distance``.
    continuous : bool
        True: the continuous potential the controller's forces derive from; False: the
        truncated one.

    Returns
    -------
    CutoffClass
        ``verdict`` ``"scalable"``, ``"catastrophic"`` or ``"undetermined"``, with its proof.
    """
    p = potential
    s = p.sensing_distance
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"sensing_distance = {s!r}: the cut-off classes need a finite s_d")
    shift = float(_u([s], p)[0]) if continuous else 0.0
    name = "u - u(s_d)" if continuous else "u"
    w0 = float(_u([0.0], p)[0]) - shift
    if not (math.isfinite(w0) and math.isfinite(shift)):
        return CutoffClass(UNDETERMINED, f"w(0) = {w0!r} is not finite", shift, None, None,
                           None)
    if w0 < -float(_margin([0.0], p, continuous)[0]):
        return CutoffClass(CATASTROPHIC, f"w(0) = {name} at 0 = {w0:.6g} < 0: N robots on "
                           "one point have energy N (N - 1) w(0) / 2", shift, None, None,
                           {"kind": "all robots on one point", "w0": w0,
                            "energy": "N (N - 1) w(0) / 2"})
    if _nonnegative(p, shift, continuous):
        return CutoffClass(SCALABLE, f"{name} >= 0 below s_d (its minimum over [0, s_d] is at "
                           "an end or at r*), so the energy is >= 0", shift, 0.0, None, None)
    found = _minorant(p, shift, continuous)
    if found is not None:
        mu, B = found
        bound = (p.c_r - B) / 2
        return CutoffClass(SCALABLE, f"{name} cut off at s_d lies above the positive-definite "
                           f"phi(r) = c_r e^(-r^2/l_r) - {B:.6g} e^(-r^2/{mu:.6g}), so "
                           f"E >= -N phi(0)/2 = -{bound:.6g} N", shift, bound, mu, None)
    integral, iscale = _integral(p, shift)
    if integral < -SIGN_MARGIN * iscale:
        witness = {"kind": "k robots on every site of a large patch of a fine lattice",
                   "integral": integral,
                   "energy_per_robot": "~ k S(a) / 2 -> -inf, a^2 S(a) -> integral < 0"}
        return CutoffClass(CATASTROPHIC, f"the integral of {name} over the disc of radius s_d "
                           f"is {integral:.6g} < 0, so lattice sums are negative at small "
                           "spacing", shift, None, None, witness)
    witness = _cluster_witness(p, shift)
    if witness is not None:
        return CutoffClass(CATASTROPHIC, f"{witness['kind']}: the sum of {name} over the "
                           "cluster is negative", shift, None, None, witness)
    return CutoffClass(UNDETERMINED, f"neither a non-negative {name}, a positive-definite "
                       "minorant nor a collapsing cluster was found", shift, None, None, None)
