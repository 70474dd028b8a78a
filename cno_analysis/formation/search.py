"""The search for the resting formations of (eq. 10): diverse starts, basin hopping, a stop rule.

One local minimisation finds the rest point its start drains to. A swarm can settle in any
stable one, so the search looks for all that matter: the lowest (by the continuous energy Phi_c,
the function the closed loop decreases, ``proofs/formation.md`` s. 6) and the one with the
smallest spacing (safe separation). Starts, in this order (:func:`diverse_starts`):

1. at each length scale the problem sets -- the pair spacing r* (Theorem 1), the N = 2 rest
   spacing under the pull (A(s) = 1/(4 alpha1)), 0.95 s_d and s_d, the pull radius
   sqrt(2 alpha1 c) at which the pull energy equals the pair energy scale c, sqrt(l_a),
   sqrt(l_r) -- a hexagonal patch, a regular polygon (N >= 3), a polygon around one robot and a
   random cloud of that density;
2. stacked subsets: the robots split into k = 1, 2, 3 piles on a polygon (a pile is a rest
   point by symmetry; the piles split when that is not stable); the single pile, the collapse,
   comes before every other structured start (second in the search, after the compact hex
   patch) when it is a minimum (:func:`collapse_curvature` >= 0), often the lowest one;
3. seeded random clouds at the scales above;
4. basin hopping: random kicks of 1/3 of the nearest spacing, alternately from the lowest and
   from the tightest minimum found.

:func:`search_minima` stops when ``patience`` starts in a row found neither a lower Phi_c nor a
smaller spacing than the best so far (after at least ``min_starts``), at ``max_starts``, or,
with a :class:`~.budget.Budget`, once its local solves have done :data:`SEARCH_WORK` units of
work (:func:`~.budget.work_done`: evaluations of Phi weighted by their pairs, and the cut-off's
KKT solves by their size): a count, not a clock, so the starts run, and so the minima found, are
the same on a fast and on a slow machine. Half of the budget spent also stops it (then the
message says so, and the result depends on the machine's speed): the rest is kept for the
spectra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .budget import Budget, work_done, work_ticks
from .closed_forms import ring_spacing
from .local import LocalMinimum, minimize_phi, reference_spacing
from .stats import spacing_stats

__all__ = ["SMALL_N", "SMALL_N_STARTS", "SEARCH_WORK", "search_work", "collapse_curvature", "length_scales", "diverse_starts",
           "initial_configurations", "compact_starts",
           "Minimum", "SearchResult", "search_minima", "search_limits"]

#: Swarms up to this size get the full search and each distinct minimum its spectrum.
SMALL_N = 50
#: The former fixed number of starts for small swarms (kept as the default minimum).
SMALL_N_STARTS = 16
#: Two minima are the same when Phi_c agrees to PHI_RTOL and the spacings to SPACING_RTOL.
PHI_RTOL = 1e-7
#: The former search's compact starts kept in the sequence (see :func:`diverse_starts`).
COMPACT_STARTS = SMALL_N_STARTS
#: Largest share of the search's work (:data:`SEARCH_WORK`) and of its clock one start may use.
START_SHARE = 0.5
START_CLOCK_SHARE = 0.5
#: Work after which a budgeted search begins no new start (calibration: docs/formation_search.md).
SEARCH_WORK = 3200.0
#: Swarm size up to which SEARCH_WORK suffices for the stop rule (calibration: same doc).
SEARCH_WORK_N = 12
SPACING_RTOL = 1e-4


def search_work(n: int) -> float:
    """The work cap of a budgeted search of N robots: :data:`SEARCH_WORK` up to
    :data:`SEARCH_WORK_N` robots, growing as N^2 above (a start's work grows with its pairs)."""
    return SEARCH_WORK * max(1.0, (n / SEARCH_WORK_N) ** 2)


def search_limits(n: int) -> tuple[int, int, int]:
    """(min_starts, max_starts, patience) for N robots: a full search up to SMALL_N robots (a
    start costs ~2 ms at N = 3 and ~30 ms at N = 50 here), a few starts above."""
    if n <= 10:
        return 16, 40, 8
    if n <= SMALL_N:
        return 2 * COMPACT_STARTS, 40, 10
    if n <= 100:
        return 4, 4, 4
    return (2, 2, 2) if n <= 400 else (1, 1, 1)


def length_scales(potential, alpha1: float) -> list[float]:
    """The distinct length scales of the problem (see the module docstring), largest last."""
    out = [reference_spacing(potential)]
    from ..pair import closed_form_spacing

    r_star = closed_form_spacing(potential)
    if r_star:
        out.append(r_star)
    if math.isfinite(alpha1):
        s2 = ring_spacing(potential, 1.0 / (4.0 * alpha1))
        if s2:
            out.append(s2)
        out.append(math.sqrt(2.0 * alpha1 * max(potential.c_a, potential.c_r)))
    lengths = [math.sqrt(potential.l_a), math.sqrt(potential.l_r)]
    s_d = potential.sensing_distance
    # lattices at the cut-off, unless it lies so far beyond every other scale that the potential
    # there is 0 in floating point (s_d = 1e300: starts at 1e300 overflow, and find nothing the
    # others miss); 1e3 x is far past any u != 0 (exp(-1e6) underflows)
    if math.isfinite(s_d) and \
            s_d <= 1e3 * max(a for a in out + lengths if math.isfinite(a) and a > 0):
        out += [0.95 * s_d, s_d]
    out += lengths
    scales: list[float] = []
    for a in out:
        if math.isfinite(a) and a > 0 and all(abs(a - b) > 0.05 * b for b in scales):
            scales.append(a)
    return scales


def _hex_lattice(n: int, spacing: float) -> np.ndarray:
    m = int(math.ceil(math.sqrt(n))) + 3
    a, b = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    pts = np.column_stack([(a + 0.5 * b).ravel(), (b * math.sqrt(3) / 2).ravel()]) * spacing
    order = np.argsort(np.einsum("ij,ij->i", pts, pts), kind="stable")
    return pts[order[:n]]


def _polygon(k: int, side: float) -> np.ndarray:
    if k == 1:
        return np.zeros((1, 2))
    radius = side / (2.0 * math.sin(math.pi / k))
    ang = 2 * math.pi * np.arange(k) / k
    return radius * np.column_stack([np.cos(ang), np.sin(ang)])


def _cloud(rng, n: int, spacing: float) -> np.ndarray:
    rad = 0.5 * spacing * math.sqrt(max(n, 2)) * np.sqrt(rng.uniform(size=n))
    ang = rng.uniform(0, 2 * math.pi, size=n)
    return np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])


def collapse_curvature(n: int, potential, alpha1: float) -> float:
    """The smallest curvature of Phi at the collapse (all N robots on P_r, a rest point by
    symmetry) off its zero modes: its Hessian is I / alpha1 plus the complete graph's Laplacian
    times u''(0) I, with eigenvalues 1 / alpha1 and 1 / alpha1 + N u''(0) (u''(0) =
    2 (c_a / l_a - c_r / l_r), from the model). > 0: a strict minimum; < 0: the piles split."""
    from ..model.numeric import radial

    curv = float(radial(np.zeros(1), potential)[2][0])
    return (1.0 / alpha1 if math.isfinite(alpha1) else 0.0) + n * curv


def diverse_starts(n: int, potential, alpha1: float = math.inf, reference=(0.0, 0.0), *,
                   seed: int = 0):
    """Yield ``(label, start)``: the structured starts of the module docstring alternating with
    the former compact starts (:func:`compact_starts`, same seed: the search sees every start
    the former 16-start search saw), then random clouds forever."""
    compact = compact_starts(n, potential, COMPACT_STARTS, seed, reference)
    structured = _structured_starts(n, potential, alpha1, reference, seed=seed)
    for k, start in enumerate(compact):
        yield ("compact start (hex patch at r*)" if k == 0 else
               f"compact random disc {k}"), start
        yield next(structured)
    yield from structured


def _structured_starts(n: int, potential, alpha1: float = math.inf, reference=(0.0, 0.0), *,
                       seed: int = 0):
    """The structured starts of the module docstring, then random clouds forever."""
    rng = np.random.default_rng(seed + 1)
    pr = np.asarray(reference, dtype=float).reshape(1, 2)
    scales = length_scales(potential, alpha1)

    def jit(a):
        return 1e-3 * a * rng.standard_normal((n, 2))

    # the collapse first when it is a minimum (then often the lowest one, and a cheap solve:
    # the jittered pile contracts); its own generator, so the starts after it are unchanged
    collapse_first = n >= 2 and collapse_curvature(n, potential, alpha1) >= 0.0
    if collapse_first:
        a = 1e-3 * scales[0]
        yield (f"1 pile of stacked robots (the collapse, a minimum), jitter {a:.3g}",
               pr + a * np.random.default_rng(seed + 2).standard_normal((n, 2)))
    # lattices and clouds at every scale (a swarm starts as a cloud; the rare unsafe
    # minima of the Fig. 5 set at N = 24 are reached from clouds), then the symmetric shapes
    for a in scales:
        yield f"hex lattice, spacing {a:.4g}", pr + _hex_lattice(n, a) + jit(a)
        yield f"random cloud, spacing {a:.4g}", pr + _cloud(rng, n, a)
    for a in scales:
        if n >= 3:
            yield f"{n}-gon, side {a:.4g}", pr + _polygon(n, a) + jit(a)
        if n >= 5:
            yield (f"{n - 1}-gon around one robot, side {a:.4g}",
                   pr + np.vstack([np.zeros((1, 2)), _polygon(n - 1, a)]) + jit(a))
    for k in ((2, 3) if collapse_first else (1, 2, 3)):
        if k >= n:
            break
        a = scales[0]
        piles = _polygon(k, a)
        yield (f"{k} pile(s) of stacked robots, side {a:.4g}",
               pr + piles[np.arange(n) % k] + jit(a))
    while True:
        a = scales[int(rng.integers(len(scales)))]
        yield f"random cloud, spacing {a:.4g}", pr + _cloud(rng, n, a * rng.uniform(0.5, 1.5))


def compact_starts(n: int, potential, n_starts: int, seed: int,
                   reference=(0.0, 0.0)) -> list[np.ndarray]:
    """The search's former starts: a jittered hexagonal patch at the pair spacing r*, then
    uniform random discs of about the same density (kept for experiments that sample the
    minima near a compact start)."""
    rng = np.random.default_rng(seed)
    s0 = min(reference_spacing(potential), 0.9 * potential.sensing_distance)
    pr = np.asarray(reference, dtype=float)
    starts = [pr + _hex_lattice(n, s0) + 0.01 * s0 * rng.standard_normal((n, 2))]
    radius = 0.5 * s0 * math.sqrt(max(n, 2))
    for _ in range(n_starts - 1):
        rad = radius * np.sqrt(rng.uniform(size=n))
        ang = rng.uniform(0, 2 * math.pi, size=n)
        starts.append(pr + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
    return starts


def initial_configurations(n: int, potential, n_starts: int, seed: int,
                           reference=(0.0, 0.0), alpha1: float = math.inf) -> list[np.ndarray]:
    """The first ``n_starts`` of :func:`diverse_starts` (positions only)."""
    gen = diverse_starts(n, potential, alpha1, reference, seed=seed)
    return [next(gen)[1] for _ in range(n_starts)]


@dataclass
class Minimum:
    """One distinct rest point found, with how often and from which start."""

    result: LocalMinimum
    label: str
    count: int = 1
    stability: str = "unresolved"
    stability_evidence: str = ""
    spectrum: object = None

    def __post_init__(self):
        self.fingerprint = _fingerprint(self.result.positions)

    @property
    def phi_c(self) -> float:
        return self.result.phi_continuous

    @property
    def min_spacing(self) -> float:
        return (spacing_stats(self.result.positions).min_spacing
                if self.result.positions.shape[0] >= 2 else math.inf)


@dataclass
class SearchResult:
    """All local solves (``records``) and the distinct converged rest points (``minima``)."""

    records: list = field(default_factory=list)
    minima: list = field(default_factory=list)
    results: list = field(default_factory=list)
    #: for each record, the Minimum its solve reached (None when it did not converge)
    owners: list = field(default_factory=list)
    stopped: str = ""
    #: the work cap or the clock stopped the search before its own stop rule (patience or
    #: max starts): the minima found are not evidence that no other one exists
    truncated: bool = False
    #: work done by the search (:func:`~.budget.work_done`), as of its last stop test
    work: float = 0.0


def _fingerprint(P: np.ndarray) -> np.ndarray:
    """Sorted pair distances (N <= 60) or sorted nearest-neighbour distances: invariant under
    the symmetries of Phi and under relabelling the robots."""
    n = P.shape[0]
    if n < 2:
        return np.zeros(0)
    if n <= 60:
        i, j = np.triu_indices(n, 1)
        return np.sort(np.linalg.norm(P[i] - P[j], axis=1))
    return np.sort(spacing_stats(P).nearest)


def _same(a: LocalMinimum, b: Minimum, length: float) -> bool:
    pa, pb = a.phi_continuous, b.phi_c
    if abs(pa - pb) > PHI_RTOL * max(1.0, abs(pa), abs(pb)):
        return False
    fa, fb = _fingerprint(a.positions), b.fingerprint
    if fa.shape != fb.shape:
        return False
    if fa.size == 0:
        return True
    # distances agree to SPACING_RTOL of the formation's size (at least the problem's length
    # scale ``length``): stacked robots (1e-9 or 1e-20 apart at the residual the solve stops
    # at) are the same formation however close they ended
    size = max(float(fa[-1]), float(fb[-1]), length)
    return float(np.max(np.abs(fa - fb))) <= SPACING_RTOL * size


def search_minima(potential, n: int, alpha1: float = math.inf, reference=(0.0, 0.0), *,
                  seed: int = 0, n_starts: int | None = None, starts=None,
                  rtol: float | None = None, method=None, backend=None,
                  budget: Budget | None = None, hops: int = 4,
                  max_work: float | None = None) -> SearchResult:
    """Run local solves from diverse starts until new starts stop finding new rest points.

    ``n_starts`` fixes the number of starts (no stop rule, no hops); ``starts`` gives them
    explicitly. Every solve is recorded; converged ones are grouped into distinct minima.
    ``max_work`` caps the work (:func:`~.budget.work_done`) of the adaptive search (default
    :data:`SEARCH_WORK` when a finite ``budget`` is given, else no cap): no new start or
    basin hop begins once that much is done.
    """
    kw = {"method": method, "backend": backend, "budget": budget}
    if rtol is not None:
        kw["rtol"] = rtol
    out = SearchResult()
    source, lo, hi, patience, hops = _start_source(potential, n, alpha1, reference, seed,
                                                   n_starts, starts, hops)
    fixed = starts is not None or n_starts is not None
    if max_work is None and budget is not None and math.isfinite(budget.seconds):
        max_work = search_work(n)
    work_cap = math.inf if fixed or max_work is None else max_work
    work0 = work_ticks()

    def used() -> float:
        out.work = work_done(since=work0)
        return out.work
    length = reference_spacing(potential)
    rng = np.random.default_rng(seed + 7919)
    quiet = 0

    def run(label, start):
        nonlocal quiet
        if budget is not None and math.isfinite(budget.seconds):
            kw["budget"] = _start_budget(budget, fixed, hi - len(out.records), work_cap)
        r = minimize_phi(start, potential, alpha1, reference, **kw)
        better = _file_result(out, r, label, n, length, potential)
        quiet = 0 if better else quiet + 1
        return r

    k = 0
    for label, start in source:
        out.stopped = _stop_reason(k, lo, hi, patience, quiet, used, work_cap, max_work, budget,
                                   fixed, out)
        if out.stopped:
            break
        run(label, start)
        k += 1
    else:
        out.stopped = out.stopped or f"{k} starts"
    for h in range(hops):
        if not out.minima or used() >= work_cap or \
                (budget is not None and budget.fraction_left() < 0.5):
            break
        # alternate: the lowest minimum (where the swarm most often rests) and the tightest
        # resting one (where an unsafe neighbour is likeliest)
        which = "lowest" if h % 2 == 0 else "tightest"
        run(f"basin hop from the {which} minimum", _hop_start(out, n, potential, rng, which))
    return out


def _start_source(potential, n, alpha1, reference, seed, n_starts, starts, hops):
    """The starts of :func:`search_minima` and its (min_starts, max_starts, patience, hops):
    given starts or a fixed number run all, with no stop rule and no hops."""
    if starts is not None:
        source = ((f"given start {i}", s) for i, s in enumerate(starts))
        lo, hi, patience = len(starts), len(starts), len(starts) + 1
        hops = 0
    elif n_starts is not None:
        gen = diverse_starts(n, potential, alpha1, reference, seed=seed)
        source = (next(gen) for _ in range(n_starts))
        lo, hi, patience = n_starts, n_starts, n_starts + 1
        hops = 0
    else:
        source = diverse_starts(n, potential, alpha1, reference, seed=seed)
        lo, hi, patience = search_limits(n)
    return source, lo, hi, patience, hops


def _start_budget(budget: Budget, fixed: bool, starts_left: int, work_cap: float) -> Budget:
    """One start's share of the budget, so a start that creeps cannot starve the others."""
    left = max(budget.remaining(), 0.0)
    if fixed:   # the clock and any work limit of the budget, shared out evenly
        return budget.share(starts_left, "start")
    # by work (the same cut on any machine), the clock only behind it
    return Budget(min(left, START_CLOCK_SHARE * budget.seconds), "start",
                  work=START_SHARE * work_cap)


def _file_result(out: SearchResult, r: LocalMinimum, label: str, n: int, length: float,
                 potential) -> bool:
    """Record one local solve in ``out`` and group it with the minima found; True when it is
    progress: a lower Phi_c or a smaller spacing than any minimum so far."""
    out.results.append(r)
    rec = {"start": label, "phi": r.phi, "phi_continuous": r.phi_continuous,
           "residual": r.residual, "status": r.status, "kind": r.kind,
           "iterations": r.iterations, "method": r.method,
           "min_spacing": spacing_stats(r.positions).min_spacing if n >= 2 else None,
           "wall_time_s": r.wall_time_s}
    if not r.success:
        rec["message"] = r.message
    out.records.append(rec)
    better = False
    owner = None
    if r.success:
        for m in out.minima:
            if _same(r, m, length):
                m.count += 1
                owner = m
                break
        else:
            owner = Minimum(r, label)
            # a continuous family of rest points yields a "new" point from every start: no progress
            lowest = min((m.phi_c for m in out.minima), default=math.inf)
            tightest = min((m.min_spacing for m in out.minima), default=math.inf)
            better = (owner.phi_c < lowest - PHI_RTOL * max(1.0, abs(lowest))
                      if math.isfinite(lowest) else True) or \
                     (owner.min_spacing < tightest * (1 - SPACING_RTOL)
                      - SPACING_RTOL * reference_spacing(potential))
            out.minima.append(owner)
    out.owners.append(owner)
    return better


def _stop_reason(k, lo, hi, patience, quiet, used, work_cap, max_work, budget, fixed,
                 out: SearchResult) -> str:
    """Why the search starts no start ``k`` ("" to go on): ``hi`` starts, ``patience`` starts
    without progress, the work cap, or half of the budget spent (see the module docstring)."""
    if k >= hi:
        return f"{hi} starts"
    if k >= lo and quiet >= patience:
        return f"{patience} starts in a row found no lower Phi_c and no smaller spacing"
    if k >= 1 and used() >= work_cap:
        out.truncated = True
        return (f"{out.work:.0f} units of work done (cap {max_work:g}; a unit is about "
                "one evaluation of Phi)")
    if budget is not None and k >= 1 and not fixed and budget.fraction_left() < 0.5:
        out.truncated = True
        return f"half of {budget.reason().split('budget of ')[-1].split(' ran')[0]} spent"
    return ""


def _hop_start(out: SearchResult, n: int, potential, rng, which: str = "lowest") -> np.ndarray:
    """A basin hop: the lowest (or the tightest resting) minimum kicked by a third of its
    median nearest spacing."""
    resting = [m for m in out.minima if m.stability != "saddle"] or out.minima
    best = (min(out.minima, key=lambda m: m.phi_c) if which == "lowest"
            else min(resting, key=lambda m: m.min_spacing)).result
    P = best.positions
    a = spacing_stats(P).median_nearest_spacing if n >= 2 else 1.0
    if not math.isfinite(a) or a <= 0:
        a = reference_spacing(potential)
    return P + (a / 3.0) * rng.standard_normal(P.shape)
