"""N-robot rest formations of the desired trajectory (eq. 10) with a fixed reference point.

The lowest stable rest point found by :func:`~.search.search_minima` and the evidence behind it.
The methods live in one module each (their public names are importable from here too):

- :mod:`.phi`: Phi, its gradient and Hessian, the continuous energy Phi_c;
- :mod:`.local`: one local solve (L-BFGS, shifted Newton, smooth active set);
- :mod:`.cutoff`: rest points with pairs on the sensing cut-off (KKT active set);
- :mod:`.search`: the starts, basin hopping and the stop rule;
- :mod:`.spectrum`: Hessian inertia (dense, Lanczos, LDL^T); :mod:`.stats`: spacings;
- :mod:`.budget`: the wall-clock budget every stage obeys.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
import scipy.linalg as sla
from scipy.sparse.linalg import ArpackNoConvergence

from ..params import PotentialParams, require_section
from .. import _blas
from .budget import Budget
from .cutoff import (CUTOFF_BAND, CutoffPair, CutoffSolution, contact_jump, cutoff_pairs,
                     solve_on_cutoff)
from .local import METHODS, LocalMinimum, minimize_phi, reference_spacing
from .phi import (BACKENDS, CONVERGED, GRAD_ATOL, GRAD_RTOL, NOT_CONVERGED, PhiTerms,
                  cutoff_shift, pair_terms, phi_terms, sensed_pairs)
from .search import SMALL_N, SMALL_N_STARTS, Minimum, initial_configurations, search_minima
from .spectrum import (DENSE_SPECTRUM_MAX, LANCZOS_MAXITER, ZERO_EIG_RTOL, Spectrum,
                       SpectrumUndetermined, hessian_spectrum, symmetry_modes)
from .stats import SpacingStats, spacing_stats

__all__ = [
    "GRAD_RTOL", "GRAD_ATOL", "ZERO_EIG_RTOL", "CUTOFF_BAND", "CONVERGED", "NOT_CONVERGED",
    "BACKENDS", "METHODS", "pair_terms", "sensed_pairs", "PhiTerms", "phi_terms",
    "cutoff_shift", "LocalMinimum", "minimize_phi", "SpacingStats", "spacing_stats",
    "Spectrum", "SpectrumUndetermined", "hessian_spectrum", "symmetry_modes", "CutoffPair",
    "cutoff_pairs", "CutoffSolution", "solve_on_cutoff", "contact_jump", "Equilibrium",
    "initial_configurations", "solve_equilibrium", "classify_local", "Budget",
    "DENSE_SPECTRUM_MAX", "LANCZOS_MAXITER", "SMALL_N", "SMALL_N_STARTS",
]

@dataclass(frozen=True)
class Equilibrium:
    """The lowest stable rest point found by the search, with its evidence.

    Attributes
    ----------
    status : str
        :data:`CONVERGED` or :data:`NOT_CONVERGED` (no start reached a rest point).
    message : str
    n_robots : int
    alpha1 : float
        inf in the pure-potential limit.
    sensing_distance : float
    positions : ndarray, shape (N, 2)
    phi : float
        Phi (pairs sensed strictly inside s_d, as (eq. 7)); ``phi_continuous`` is Phi_c.
    residual : float
        ||grad Phi||_inf at ``positions`` (the KKT residual for an on-cutoff point).
    tolerance : float
        The residual required for :data:`CONVERGED` (GRAD_RTOL * force scale).
    spacing : SpacingStats
    spectrum : Spectrum or None
        Of the Hessian (interior) or of the Lagrangian on the tangent space (on-cutoff).
    stable : bool
        Strict local minimum of Phi_c (modulo projected symmetries).
    cutoff : list[CutoffPair]
        Pairs within CUTOFF_BAND of s_d.
    starts : list[dict]
        Every local solve: start, phi, residual, status, kind, stability of its end point.
    distinct_minima : int
        Number of distinct converged rest points that are not saddles.
    wall_time_s : float
    kind : str
        "interior" or "on-cutoff".
    contacts : list[dict]
        Pairs on the cut-off with their multipliers (on-cutoff only).
    stability, stability_evidence : str
        "strict_minimum" / "saddle" / "degenerate" / "unresolved" and why.
    minima : list[dict]
        The distinct rest points: phi, phi_continuous, min_spacing, kind, stability, count.
    search_stopped : str
        Why the search stopped.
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
    kind: str = "interior"
    contacts: list = field(default_factory=list)
    stability: str = "unresolved"
    stability_evidence: str = ""
    minima: list = field(default_factory=list)
    phi_continuous: float = math.nan
    search_stopped: str = ""
    search_truncated: bool = False
    contact_jump: float = math.nan

    @property
    def success(self) -> bool:
        return self.status == CONVERGED

    def to_dict(self) -> dict:
        return {
            "status": self.status, "message": self.message, "n_robots": self.n_robots,
            "alpha1": self.alpha1, "sensing_distance": self.sensing_distance,
            "phi": self.phi, "phi_continuous": self.phi_continuous, "residual": self.residual,
            "tolerance": self.tolerance, **self.spacing.to_dict(),
            "stable": self.stable, "kind": self.kind, "stability": self.stability,
            "spectrum": self.spectrum.to_dict() if self.spectrum else None,
            "contacts": self.contacts,
            "cutoff_pairs": len(self.cutoff),
            "max_cutoff_force_jump": max((c.force_jump for c in self.cutoff), default=0.0),
            "starts": self.starts, "distinct_minima": self.distinct_minima,
            "minima": self.minima, "search_stopped": self.search_stopped,
            "search_truncated": self.search_truncated,
            "wall_time_s": self.wall_time_s,
        }


def classify_local(r: LocalMinimum, potential, alpha1, reference, backend=None):
    """``(stability, evidence, spectrum)`` of a converged local solve's end point.

    Interior: the projected Hessian's inertia (negative -> saddle, zero -> degenerate).
    On-cutoff: the one-sided test of :meth:`~.cutoff.CutoffSolution.stability`.
    """
    if not r.success:
        return "unresolved", "not converged", None
    if r.kind == "on-cutoff":
        st, why = r.cutoff.stability()
        return st, why, r.cutoff.spectrum
    try:
        spec = hessian_spectrum(r.positions, potential, alpha1, reference, backend=backend)
    except ArpackNoConvergence:
        return "unresolved", (f"the Hessian spectrum (Lanczos) did not converge in "
                              f"{LANCZOS_MAXITER} restarts"), None
    except SpectrumUndetermined as exc:
        return "unresolved", f"the Hessian spectrum is undetermined: {exc}", None
    if spec.negative:
        return "saddle", f"{spec.negative} negative Hessian eigenvalue(s)", spec
    if spec.zero:
        return "degenerate", f"{spec.zero} zero Hessian eigenvalue(s) beyond the symmetries", spec
    return "strict_minimum", f"Hessian positive definite (smallest {spec.min_eigenvalue:.3g})", spec


def _escape_saddle(best: LocalMinimum, spec: Spectrum, potential, alpha1, reference, rtol,
                   method, backend, budget):
    """Minimise again from both sides of the saddle along its most negative eigenvector."""
    t = phi_terms(best.positions, potential, alpha1, reference, sparse=False, backend=backend)
    H = t.hessian.toarray() if hasattr(t.hessian, "toarray") else t.hessian
    _, V = sla.eigh(H, driver="evd")
    v = V[:, 0].reshape(-1, 2)
    step = 0.05 * reference_spacing(potential) / max(np.max(np.abs(v)), 1e-300)
    return [minimize_phi(best.positions + sgn * step * v, potential, alpha1, reference,
                         rtol=rtol, method=method, backend=backend, budget=budget)
            for sgn in (1.0, -1.0)]


@_blas.limited()
def solve_equilibrium(potential: PotentialParams, n_robots: int, alpha1: float = math.inf,
                      reference: ArrayLike = (0.0, 0.0), *, seed: int = 0, n_starts: int | None = None,
                      starts: list | None = None, spectrum: bool = True,
                      rtol: float = GRAD_RTOL, max_escapes: int = 3,
                      method: str | None = None, backend: str | None = None,
                      budget: Budget | float | None = None) -> Equilibrium:
    """Rest formation of (eq. 10) for ``n_robots`` robots: the lowest stable rest point found.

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
        A fixed number of starts; ``None`` runs the adaptive search of
        :func:`~.search.search_minima` (diverse starts until new ones find nothing new).
    starts : list of (N, 2) arrays, optional
        Explicit starts instead of generated ones.
    spectrum : bool
        Classify the rest points (Hessian or one-sided test) and pick the lowest stable one.
    rtol : float
        Convergence tolerance on ||grad Phi||_inf relative to the force scale.
    max_escapes : int
        If every rest point found is a saddle, push the lowest along its most negative
        eigenvector and minimise again, at most this many times.
    method, backend
        Local solver and pair-term backend, see :func:`~.local.minimize_phi`.
    budget : Budget or seconds, optional
        Wall-clock limit for the whole solve; a search cut short says so in ``message``.

    Returns
    -------
    Equilibrium
        ``status`` (``converged`` / ``not_converged``), ``positions``, ``spacing``
        (:func:`spacing_stats`), ``spectrum``, ``kind`` and the evidence of the search.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> eq = solve_equilibrium(DEFAULT.potential, 2, alpha1=0.5)
    >>> eq.status, round(eq.spacing.min_spacing, 6)  # root of A(s) = 1/(4 alpha1)
    ('converged', 0.450292)
    """
    require_section(potential, "potential")
    t0 = time.perf_counter()
    if not isinstance(budget, Budget):
        budget = Budget(math.inf if budget is None else float(budget), "formation solve")
    found = search_minima(potential, n_robots, alpha1, reference, seed=seed, n_starts=n_starts,
                          starts=starts, rtol=rtol, method=method, backend=backend,
                          budget=budget)
    records = found.records
    _classify_minima(found, spectrum and n_robots <= SMALL_N, spectrum, potential, alpha1,
                     reference, backend, budget)
    resting = [m for m in found.minima if m.stability != "saddle"]
    pool = resting or found.minima
    best_m = min(pool, key=lambda m: m.phi_c) if pool else None
    if spectrum and 2 * n_robots <= DENSE_SPECTRUM_MAX:
        best_m = _escape_saddles(found, best_m, max_escapes, potential, alpha1, reference, rtol,
                                 method, backend, budget)
    _label_records(records, found)
    return _equilibrium(found, best_m, spectrum, potential, n_robots, alpha1, backend, budget,
                        t0)


def _equilibrium(found, best_m, spectrum, potential, n_robots, alpha1, backend, budget, t0):
    """The :class:`Equilibrium` of the lowest rest point ``best_m`` (None: the best residual)."""
    records = found.records
    minima = [{"phi": m.result.phi, "phi_continuous": m.phi_c, "min_spacing": m.min_spacing,
               "kind": m.result.kind, "stability": m.stability, "count": m.count,
               "first_start": m.label} for m in sorted(found.minima, key=lambda m: m.phi_c)]
    if best_m is None:
        best = min(found.results, key=lambda r: r.residual)
        stab, why, spec = "unresolved", "not converged", None
    else:
        best = best_m.result
        stab, why, spec = best_m.stability, best_m.stability_evidence, best_m.spectrum
        if not spectrum:
            stab, why, spec = "unresolved", "not classified (spectrum=False)", None
    stats = spacing_stats(best.positions)
    n_rest = sum(1 for m in found.minima if m.stability != "saddle")
    contacts = []
    if best.success and best.kind == "on-cutoff":
        contacts = best.cutoff.contacts
    return Equilibrium(
        status=best.status, message=_message(best, found, budget), n_robots=n_robots,
        alpha1=alpha1, sensing_distance=potential.sensing_distance, positions=best.positions,
        phi=best.phi, residual=best.residual, tolerance=best.tolerance, spacing=stats,
        spectrum=spec, stable=bool(stab == "strict_minimum"),
        cutoff=cutoff_pairs(best.positions, potential, backend=backend), starts=records,
        distinct_minima=n_rest, wall_time_s=time.perf_counter() - t0, kind=best.kind,
        contacts=contacts, stability=stab, stability_evidence=why, minima=minima,
        phi_continuous=best.phi_continuous, search_stopped=found.stopped,
        search_truncated=found.truncated,
        contact_jump=contact_jump(potential))


def _classify_minima(found, classify, spectrum, potential, alpha1, reference, backend, budget):
    """Classify every minimum (``classify``) or, with ``spectrum``, only the lowest; in place.

    Stops classifying (its stop reason) when the budget ran out: the rest are "unresolved".
    Assumes the validated input of :func:`solve_equilibrium`.
    """
    for m in found.minima:
        if classify or (spectrum and m is min(found.minima, key=lambda q: q.phi_c)):
            if budget.expired():
                m.stability, m.stability_evidence = "unresolved", budget.reason()
                continue
            m.stability, m.stability_evidence, m.spectrum = classify_local(
                m.result, potential, alpha1, reference, backend)


def _escape_saddles(found, best_m, max_escapes, potential, alpha1, reference, rtol, method,
                    backend, budget):
    """While the lowest rest point is an interior saddle, minimise again from both its sides.

    Each escape that lowers Phi_c is recorded and classified; returns the new lowest minimum.
    Stops (its stop reason): the lowest is not an interior saddle, ``max_escapes`` escapes, an
    escape that found nothing lower, or the budget. Assumes the validated input of
    :func:`solve_equilibrium`.
    """
    escapes = 0
    while (best_m is not None and best_m.stability == "saddle"
           and best_m.result.kind == "interior" and escapes < max_escapes
           and not budget.expired()):
        escapes += 1
        cand = [c for c in _escape_saddle(best_m.result, best_m.spectrum, potential, alpha1,
                                          reference, rtol, method, backend, budget)
                if c.success and c.phi_continuous < best_m.phi_c]
        found.owners.extend([None] * len(cand))
        found.records.extend({"start": "saddle escape", "phi": c.phi,
                              "phi_continuous": c.phi_continuous, "residual": c.residual,
                              "status": c.status, "kind": c.kind, "iterations": c.iterations,
                              "method": c.method + " (saddle escape)",
                              "min_spacing": spacing_stats(c.positions).min_spacing}
                             for c in cand)
        if not cand:
            break
        c = min(cand, key=lambda r: r.phi_continuous)
        best_m = Minimum(c, "saddle escape")
        best_m.stability, best_m.stability_evidence, best_m.spectrum = classify_local(
            c, potential, alpha1, reference, backend)
        found.minima.append(best_m)
    return best_m


def _label_records(records, found) -> None:
    """Each record learns the classification of the rest point it reached (in place)."""
    for rec, m in zip(records, found.owners + [None] * (len(records) - len(found.owners))):
        rec["stability"] = m.stability if m is not None else "unresolved"
        neg = m.spectrum.negative if m is not None and m.spectrum is not None else None
        if m is not None and m.stability == "saddle" and not neg:
            neg = 1   # an unstable sliding point on the cut-off counts as one unstable mode
        rec["negative_eigenvalues"] = neg


def _message(best: LocalMinimum, found, budget: Budget) -> str:
    """The solve's message: the lowest rest point and the search's stop, or why none converged."""
    if best.success:
        msg = (f"lowest of {len(found.minima)} distinct rest point(s) from {len(found.records)} "
               f"local solves ({found.stopped}): Phi_c = {best.phi_continuous:.12g}, "
               f"{best.message}")
    else:
        reasons = sorted({r.message.split('; ')[-1] for r in found.results if not r.success})
        msg = (f"no start converged ({found.stopped}); best residual: {best.message}"
               + (f"; reasons seen: {' | '.join(reasons[:3])}" if reasons else ""))
    if budget.expired():
        msg += f"; {budget.reason()}"
    return msg
