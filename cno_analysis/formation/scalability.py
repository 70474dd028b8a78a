"""H-stability of the Gaussian pair potential and spacing-vs-N curves (``proofs/scalability.md``).

A pair potential u is *H-stable* when the interaction energy is bounded below linearly,
1/2 sum_{i != j} u(|x_i - x_j|) >= -B N for every N and every configuration; otherwise it is
*catastrophic* and N robots can lower their energy per robot without bound by crowding, so the
spacing shrinks as N grows. For u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a} in the plane the 2-D
Fourier transform is::

    u_hat(k) = pi (c_r l_r e^{-l_r k^2/4} - c_a l_a e^{-l_a k^2/4}),

and (derivations in ``proofs/scalability.md``):

- l_r < l_a: H-stable iff c_r l_r >= c_a l_a (then u_hat >= 0, u is positive definite and
  E >= -N u(0)/2); catastrophic otherwise (u_hat(0) = integral of u < 0: the lattice sum
  S(a) = sum_{x in aZ^2} u(|x|) is negative for small a, and k robots stacked on every site of a
  large patch have energy per robot ~ k S(a)/2 -> -inf).
- l_r > l_a: H-stable iff c_r >= c_a (then u >= 0 everywhere); catastrophic otherwise
  (u(0) = c_r - c_a < 0: N robots on one point have energy N(N-1) u(0)/2).

The classification is ``"scalable"`` (H-stable) or ``"catastrophic"``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..model import numeric as num
from ..params import PotentialParams, require_section
from ..progress import Progress, checked
from . import equilibrium as eqm
from . import truncated as trc
from .budget import Budget

__all__ = [
    "SCALABLE",
    "CATASTROPHIC",
    "fourier_transform",
    "lattice_sum",
    "HStability",
    "h_stability",
    "h_stability_status",
    "CurvePoint",
    "SpacingCurve",
    "spacing_curve",
    "DEFAULT_NS",
]

SCALABLE = "scalable"
CATASTROPHIC = "catastrophic"
UNDETERMINED = "undetermined"

#: Robot counts of the full spacing-vs-N study (issue 4: N = 2 ... 1000).
DEFAULT_NS = (2, 3, 4, 5, 7, 10, 14, 20, 30, 50, 70, 100, 200, 500, 1000)


def fourier_transform(k, potential):
    """u_hat(k) = pi (c_r l_r e^{-l_r k^2/4} - c_a l_a e^{-l_a k^2/4}), the 2-D transform of u.

    Closed form derived in ``proofs/scalability.md`` (each Gaussian e^{-r^2/l} transforms to
    pi l e^{-l k^2/4}); tested against a Hankel-transform quadrature of the CasADi model.
    """
    k = np.asarray(k, dtype=float)
    p = potential
    # k^2 overflows beyond k ~ 1e154 (the k grid of a subnormal l_r); e^{-l k^2/4} is then 0
    with np.errstate(over="ignore"):
        return math.pi * (p.c_r * p.l_r * np.exp(-p.l_r * k * k / 4)
                          - p.c_a * p.l_a * np.exp(-p.l_a * k * k / 4))


#: Lattice sites (of the symmetry wedge) a lattice sum may evaluate: about 0.1 s of work. A
#: spacing a this far below the reach (length scales 1e6 apart) has no lattice witness.
LATTICE_MAX_SITES = 2_000_000


def _wedge_size(potential, a: float, cutoff: bool) -> tuple[float, float]:
    """(reach, number of wedge sites) of :func:`lattice_sum` at spacing ``a``."""
    reach = 10.0 * math.sqrt(max(potential.l_a, potential.l_r))
    if cutoff and math.isfinite(potential.sensing_distance):
        reach = min(reach, potential.sensing_distance)
    m = reach / a   # in floats: an int m of 1e156 overflowed in the division below
    if not math.isfinite(m):
        return reach, math.inf
    m = float(math.floor(m))
    return reach, (m + 1.0) * (m + 2.0) / 2.0


def lattice_sum(potential, a: float, *, cutoff: bool = False) -> float:
    """S(a) = sum over the square lattice a Z^2 of u(|x|), the origin included.

    Evaluated with the CasADi pair potential on every site with |x| <= 10 sqrt(max(l_a, l_r))
    (beyond it both Gaussians are below e^{-100}); with ``cutoff`` only sites with |x| < s_d.
    ValueError when that is more than :data:`LATTICE_MAX_SITES` sites.
    """
    reach, sites = _wedge_size(potential, a, cutoff)
    if not sites <= LATTICE_MAX_SITES:
        raise ValueError(f"the lattice sum at spacing {a:.4g} within {reach:.4g} has {sites:.3g} "
                         f"sites (at most {LATTICE_MAX_SITES})")
    m = int(math.floor(reach / a))
    # The lattice and the disc are symmetric under the 8 symmetries of the square: u is
    # evaluated on the wedge 0 <= j <= i only, each site weighted by the size of its orbit.
    i, j = np.tril_indices(m + 1)
    weight = np.where(i == 0, 1.0, np.where((j == 0) | (j == i), 4.0, 8.0))
    d = np.column_stack([i * a, j * a])
    r2 = np.einsum("ij,ij->i", d, d)
    keep = r2 < reach * reach if cutoff else r2 <= reach * reach
    return float(np.dot(weight[keep], num.pair_potential_batch(d[keep], potential)))


@dataclass(frozen=True)
class HStability:
    """H-stability of the pair potential, with the numbers behind the verdict.

    Attributes
    ----------
    h_stable : bool
    verdict : str
        ``"scalable"`` or ``"catastrophic"`` (the untruncated potential of eq. 6-7).
    case : str
        Which branch of the theorem applies.
    reason : str
    integral_u : float
        u_hat(0) = pi (c_r l_r - c_a l_a), the integral of u over the plane.
    u_at_zero : float
        u(0) = c_r - c_a.
    fourier_min : float
        min over k of u_hat(k) on a grid (>= 0 iff u is positive definite).
    lower_bound_B : float or None
        B with E >= -B N when H-stable.
    witness : dict or None
        A configuration family whose energy per robot -> -inf, when catastrophic.
    with_cutoff : str
        ``"scalable"``, ``"catastrophic"`` or ``"undetermined"`` for u truncated at s_d,
        u 1{r < s_d}.
    with_cutoff_reason : str
    controller : str
        The same for the continuous potential (u - u(s_d)) 1{r < s_d} whose negative gradient
        is the cut-off force of (eq. 6-7): the energy the swarm decreases, so the verdict on
        scalability for a finite s_d (:mod:`.truncated`).
    controller_reason : str
    controller_B : float or None
        B with E >= -B N for that potential, when proved H-stable.
    controller_witness : dict or None
        Its collapsing family, when catastrophic.
    """

    h_stable: bool
    verdict: str
    case: str
    reason: str
    integral_u: float
    u_at_zero: float
    fourier_min: float
    lower_bound_B: float | None
    witness: dict | None
    with_cutoff: str
    with_cutoff_reason: str
    controller: str
    controller_reason: str
    controller_B: float | None
    controller_witness: dict | None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _catastrophic_witness(potential) -> dict | None:
    """A collapsing family of the untruncated u (the cut-off potentials: :mod:`.truncated`)."""
    u0 = float(num.pair_potential_batch([[0.0, 0.0]], potential)[0])
    if u0 < 0:
        return {"kind": "all robots on one point", "u0": u0,
                "energy": "N (N - 1) u(0) / 2", "energy_per_robot_at_N_100": 99 * u0 / 2}
    a = 0.5 * math.sqrt(min(potential.l_a, potential.l_r))
    for _ in range(12):
        if not _wedge_size(potential, a, False)[1] <= LATTICE_MAX_SITES:
            return None  # length scales too far apart for a lattice (smaller a: more sites)
        S = lattice_sum(potential, a)
        if S < 0:
            return {"kind": "k robots on every site of a large patch of the lattice a Z^2",
                    "lattice_spacing": a, "lattice_sum": S,
                    "energy_per_robot": "~ k S(a) / 2 - u(0) / 2 -> -inf as k grows",
                    "energy_per_robot_at_k_100": 100 * S / 2 - u0 / 2}
        a *= 0.7
    return None


def _distinct(a: float, b: float) -> tuple[str, str]:
    """a and b to 6 digits, or to all 17 when 6 would print a comparison of unequal floats as
    "0.07 < 0.07" (0.7 * 0.1 = 0.06999999999999999 against 0.07)."""
    fa, fb = f"{a:.6g}", f"{b:.6g}"
    return (fa, fb) if fa != fb or a == b else (repr(a), repr(b))


def h_stability(potential: PotentialParams) -> HStability:
    """Classify the pair potential as H-stable (``"scalable"``) or ``"catastrophic"``.

    The pair energy u of (eq. 6-7) (repulsive sign of eq. 7) is H-stable, E >= -B N for every
    N-robot configuration, iff (l_r < l_a) c_r l_r >= c_a l_a (u positive definite: its
    Fourier transform u_hat >= 0), or (l_r > l_a) c_r >= c_a (u >= 0); otherwise the energy
    per robot of a collapsing family goes to -inf (the ``witness``). With a finite s_d the
    controller's potential is cut off: ``with_cutoff`` classifies u 1{r < s_d} and
    ``controller`` the continuous (u - u(s_d)) 1{r < s_d}, the energy the swarm decreases, which
    decides scalability (:mod:`.truncated`).

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section.

    Returns
    -------
    HStability
        ``h_stable``, ``verdict``, ``case``, ``reason`` and the numbers behind them.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> h_stability(DEFAULT.potential).verdict        # Fig. 5: c_r l_r = 0.1 < c_a l_a = 1
    'catastrophic'
    """
    p = require_section(potential, "potential")
    integral = float(fourier_transform(0.0, p))
    u0 = float(num.pair_potential_batch([[0.0, 0.0]], p)[0])
    k = np.linspace(0.0, 40.0 / math.sqrt(min(p.l_a, p.l_r)), 4001)
    fmin = float(np.min(fourier_transform(k, p)))
    if p.l_r < p.l_a:
        case = "l_r < l_a"
        stable = p.c_r * p.l_r >= p.c_a * p.l_a
        rep, att = _distinct(p.c_r * p.l_r, p.c_a * p.l_a)
        reason = (f"c_r l_r = {rep} {'>=' if stable else '<'} c_a l_a = {att}: "
                  + ("u_hat(k) >= 0 for all k, u is positive definite"
                     if stable else f"the integral of u is {integral:.6g} < 0"))
    else:
        case = "l_r > l_a"
        stable = p.c_r >= p.c_a
        rep, att = _distinct(p.c_r, p.c_a)
        reason = (f"c_r = {rep} {'>=' if stable else '<'} c_a = {att}: "
                  + ("u(r) >= 0 for every r" if stable else f"u(0) = {u0:.6g} < 0"))
    B = None
    witness = None
    if stable:
        B = u0 / 2 if p.l_r < p.l_a else 0.0
    else:
        witness = _catastrophic_witness(p)
    # The cut-off at s_d (eq. 6): the truncated u and the continuous u - u(s_d) the
    # controller's forces derive from (formation/truncated.py).
    s_d = p.sensing_distance
    if not math.isfinite(s_d):
        same = SCALABLE if stable else CATASTROPHIC
        cut = cont = trc.CutoffClass(same, "no cut-off (s_d = inf): the untruncated verdict",
                                     0.0, B, None, witness)
    else:
        cut = trc.classify(p, continuous=False)
        cont = trc.classify(p, continuous=True)
    return HStability(stable, SCALABLE if stable else CATASTROPHIC, case, reason, integral, u0,
                      fmin, B, witness, cut.verdict, cut.reason, cont.verdict, cont.reason,
                      cont.lower_bound_B, cont.witness)


def h_stability_status(h: HStability, sensing_distance: float) -> tuple[str, str]:
    """check's ``scalability.h_stability`` status and the verdict's wording.

    With a finite s_d the controller's potential, (u - u(s_d)) 1{r < s_d} (``h.controller``),
    decides: ``pass`` when H-stable, ``fail`` when catastrophic, ``inconclusive`` when neither
    is proved; without a cut-off the untruncated theorem (``h.h_stable``).
    """
    from ..status import FAIL, INCONCLUSIVE, PASS

    untruncated = f"untruncated u {h.verdict} ({h.case}): {h.reason}"
    if not math.isfinite(sensing_distance):
        return (PASS if h.h_stable else FAIL), untruncated
    status = {SCALABLE: PASS, CATASTROPHIC: FAIL}.get(h.controller, INCONCLUSIVE)
    return status, (f"with the cut-off at s_d (eq. 6) the energy the swarm decreases, "
                    f"(u - u(s_d)) 1{{r < s_d}}, is {h.controller}: {h.controller_reason} "
                    f"[{untruncated}]")


#: Starts added for an N whose single start did not converge.
CURVE_EXTRA_STARTS = 2


@dataclass(frozen=True)
class CurvePoint:
    """One equilibrium of a spacing-vs-N curve."""

    n_robots: int
    status: str
    min_spacing: float
    mean_nearest_spacing: float
    median_nearest_spacing: float
    radius: float
    residual: float
    tolerance: float
    wall_time_s: float
    #: "interior" / "on-cutoff" (pairs resting at s_d); why a point did not converge
    kind: str = "interior"
    reason: str = ""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SpacingCurve:
    """Equilibrium spacing against N for one variant (pull on/off, cut-off on/off).

    ``exponent`` is the least-squares slope of log(median nearest spacing) against log N over
    the converged points with N >= 10 (None with fewer than two): ~0 when spacing stays put,
    negative when it shrinks (about -1/2 for a collapse into a cluster of fixed size).
    """

    pull: bool
    cutoff: bool
    alpha1: float
    sensing_distance: float
    points: list[CurvePoint] = field(default_factory=list)

    @property
    def exponent(self) -> float | None:
        pts = [p for p in self.points if p.status == eqm.CONVERGED and p.n_robots >= 10
               and p.median_nearest_spacing > 0]
        if len(pts) < 2:
            return None
        x = np.log([p.n_robots for p in pts])
        y = np.log([p.median_nearest_spacing for p in pts])
        return float(np.polyfit(x, y, 1)[0])

    def first_unsafe(self, min_distance: float) -> int | None:
        """Smallest N whose converged equilibrium has a pair closer than ``min_distance``."""
        for p in self.points:
            if p.status == eqm.CONVERGED and p.min_spacing < min_distance:
                return p.n_robots
        return None

    def to_dict(self) -> dict:
        return {"pull": self.pull, "cutoff": self.cutoff, "alpha1": self.alpha1,
                "sensing_distance": self.sensing_distance, "exponent": self.exponent,
                "points": [p.to_dict() for p in self.points]}


def spacing_curve(potential: PotentialParams, alpha1: float, ns: Sequence[int] = DEFAULT_NS,
                  *, pull: bool = True, cutoff: bool = True,
                  reference: ArrayLike = (0.0, 0.0), seed: int = 0,
                  n_starts: int | None = 1, progress: Progress | None = None,
                  budget: Budget | None = None) -> SpacingCurve:
    """Equilibrium spacing for each N in ``ns``.

    Parameters
    ----------
    potential : PotentialParams
    alpha1 : float
        Formation gain of (eq. 10); ignored when ``pull`` is False (alpha1 -> inf).
    ns : sequence of int
    pull, cutoff : bool
        Keep the alpha1 pull toward P_r / the sensing cut-off s_d.
    seed, n_starts
        Multi-start settings of :func:`~.equilibrium.solve_equilibrium`.
    progress : callable, optional
        Called with one line per finished N (``[2/5] N = 20: converged, min spacing ...``);
        the numbers are in the returned curve's ``points``.
    budget : Budget, optional
        CPU-time limit, and optionally work limit (``Budget(work=...)``, the same cut on any
        machine), for the whole curve, each shared out evenly over the N still to do; a point
        cut short is ``not_converged`` with the reason.

    Returns
    -------
    SpacingCurve
        One :class:`CurvePoint` per N (status, min / mean / median nearest spacing, radius);
        ``exponent`` is the log-log slope of the median spacing against N.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> lines = []
    >>> c = spacing_curve(DEFAULT.potential, 0.5, [2, 3], progress=lines.append)
    >>> [(p.n_robots, round(p.min_spacing, 6)) for p in c.points]   # = n2_spacing, n3_spacing
    [(2, 0.450292), (3, 0.466188)]
    >>> lines[0]                                                      # doctest: +ELLIPSIS
    '[1/2] N = 2: converged, min spacing 0.45029 in ... s'
    """
    require_section(potential, "potential")
    progress = checked(progress)
    pot = potential if cutoff else dataclasses.replace(potential, sensing_distance=math.inf)
    a1 = alpha1 if pull else math.inf
    curve = SpacingCurve(pull, cutoff, a1, pot.sensing_distance)
    ns = list(ns)
    for k, n in enumerate(ns):
        share = None if budget is None else budget.share(len(ns) - k)
        eq = eqm.solve_equilibrium(pot, int(n), a1, reference, seed=seed, n_starts=n_starts,
                                   spectrum=False, budget=share)
        if not eq.success and n_starts is not None and (budget is None or not budget.expired()):
            # one start can drain to a point the solver cannot settle (a jammed cut-off
            # packing): the next starts of the same search, within a new even share of what
            # is left of the whole curve's budget (this N's share is often spent by then)
            eq = eqm.solve_equilibrium(pot, int(n), a1, reference, seed=seed,
                                       n_starts=n_starts + CURVE_EXTRA_STARTS, spectrum=False,
                                       budget=None if budget is None else
                                       budget.share(len(ns) - k))
        reason = "" if eq.success else eq.message
        pt = CurvePoint(int(n), eq.status, eq.spacing.min_spacing,
                        eq.spacing.mean_nearest_spacing, eq.spacing.median_nearest_spacing,
                        eq.spacing.radius, eq.residual, eq.tolerance, eq.wall_time_s,
                        eq.kind, reason[:400])
        curve.points.append(pt)
        if progress is not None:
            progress(f"[{k + 1}/{len(ns)}] N = {pt.n_robots}: {pt.status}, min spacing "
                     f"{pt.min_spacing:.5g} in {pt.wall_time_s:.2f} s")
    return curve
