"""Two robots under the pair potential: r* two ways, its stability and its sensing (eq. 6-7).

:func:`analyse_pair` combines the rootfinder (:mod:`.rootfinder`), the closed form
(:mod:`.closed_form`) and the Hessian (:mod:`.stability`) into one :class:`PairAnalysis`.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import threading
from dataclasses import dataclass

import numpy as np

from ..model import numeric as num
from ..params import PotentialParams, require_section
from .closed_form import closed_form_spacing
from .rootfinder import rootfinder_spacing
from .stability import radial_stability, scaled_hessian

__all__ = ["PairAnalysis", "analyse_pair", "analyse_pair_uncached"]


@dataclass(frozen=True)
class PairAnalysis:
    """Everything known about two robots under the pair potential.

    Attributes
    ----------
    exists : bool
        u'(r) = 0 has a root r* > 0.
    spacing : float or None
        r* from the rootfinder (``None`` when no equilibrium exists).
    closed_form_spacing : float or None
    spacing_rel_error : float or None
        |rootfinder - closed form| / closed form.
    rootfinder_status : str
    stable : bool
        ``stability == "strict_minimum"``: the radial Hessian eigenvalue u''(r*) is > 0 beyond
        its error bound (the tangential one is exactly 0).
    hessian_eigenvalues : list[float] or None
        [radial, tangential] of the 2x2 Hessian of u(|p|) at |p| = r*.
    sensed_at_equilibrium : bool
        r* < s_d: a neighbour at the equilibrium distance is sensed at all.
    cutoff_force_jump : float
        |f| just inside s_d (0 when s_d is infinite): the force drops to 0 outside.
    max_force : float
        Largest |f| over r, for scale.
    equilibrium_energy : float or None
        u(r*).
    stability : str
        ``"strict_minimum"``, ``"maximum"`` (u''(r*) < 0), ``"unresolved"`` (u''(r*) not finite
        or within its error bound of 0, see :func:`radial_stability`) or ``"none"`` (no r*).
    stability_evidence : str
        Why.
    """

    exists: bool
    spacing: float | None
    closed_form_spacing: float | None
    spacing_rel_error: float | None
    rootfinder_status: str
    rootfinder_message: str
    stable: bool
    hessian_eigenvalues: list[float] | None
    sensed_at_equilibrium: bool
    cutoff_force_jump: float
    max_force: float
    equilibrium_energy: float | None
    stability: str = "none"
    stability_evidence: str = ""


def _max_force(potential) -> float:
    r = np.geomspace(1e-4, 10.0 * math.sqrt(max(potential.l_a, potential.l_r)), 4000)
    _, du, _ = num.radial(r, potential)
    return float(np.max(np.abs(du)))


#: analyse_pair's last results, keyed by the exact bits of the potential: check's ``pair`` and
#: ``theorem1`` sections both need the pair analysis of one parameter set (a sweep point).
_RECENT: collections.OrderedDict = collections.OrderedDict()
_RECENT_SIZE = 8
_RECENT_LOCK = threading.Lock()


def _potential_key(potential) -> tuple:
    return tuple(float(getattr(potential, f)).hex()
                 for f in ("c_a", "l_a", "c_r", "l_r", "sensing_distance"))


def analyse_pair(potential: PotentialParams) -> PairAnalysis:
    """Equilibrium spacing, Hessian and sensing of two robots (eq. 6-7, Theorem 1).

    A deterministic function of the potential; the last few results are kept (per process,
    keyed by the exact bits of its five numbers) and returned as copies.

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section (``params.potential``), ``sensing_distance`` included.

    Returns
    -------
    PairAnalysis
        ``exists`` / ``spacing`` from :func:`rootfinder_spacing`, checked against
        :func:`closed_form_spacing` (``spacing_rel_error``); ``stable`` from
        :func:`pair_hessian`; ``sensed_at_equilibrium`` is r* < s_d.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (a whole
        ``Params`` included: pass ``params.potential``).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> a = analyse_pair(DEFAULT.potential)                   # Fig. 5 parameters
    >>> round(a.spacing, 6), a.stable, a.sensed_at_equilibrium
    (0.505809, True, True)
    """
    require_section(potential, "potential")
    key = _potential_key(potential)
    with _RECENT_LOCK:
        hit = _RECENT.get(key)
    if hit is None:
        hit = analyse_pair_uncached(potential)
        with _RECENT_LOCK:
            _RECENT[key] = hit
            while len(_RECENT) > _RECENT_SIZE:
                _RECENT.popitem(last=False)
    # a fresh list: the cached result stays what was computed whatever a caller does with it
    eig = None if hit.hessian_eigenvalues is None else list(hit.hessian_eigenvalues)
    return dataclasses.replace(hit, hessian_eigenvalues=eig)


def analyse_pair_uncached(potential) -> PairAnalysis:
    """:func:`analyse_pair` evaluated afresh, past the per-process cache."""
    closed = closed_form_spacing(potential)
    root = rootfinder_spacing(potential)
    s_d = potential.sensing_distance
    jump = 0.0
    if math.isfinite(s_d):
        _, du, _ = num.radial(np.array([s_d]), potential)
        jump = float(abs(du[0]))
    spacing = root.spacing
    rel = None
    if spacing is not None and closed is not None:
        rel = abs(spacing - closed) / closed
    if spacing is None:
        return PairAnalysis(False, None, closed, rel, root.status, root.message, False, None,
                            False, jump, _max_force(potential), None)
    scaled = scaled_hessian(spacing, potential)
    stability, why = radial_stability(scaled, rel)
    with np.errstate(over="ignore", under="ignore"):  # the true value may leave the range
        hess = np.ldexp(scaled.hessian, scaled.exponent)
    radial = float(hess[0, 0])       # along p = (r, 0)
    tangential = float(hess[1, 1])   # across it; off-diagonals vanish by symmetry
    u, _, _ = num.radial(np.array([spacing]), potential)
    return PairAnalysis(
        exists=True,
        spacing=spacing,
        closed_form_spacing=closed,
        spacing_rel_error=rel,
        rootfinder_status=root.status,
        rootfinder_message=root.message,
        stable=stability == "strict_minimum",
        hessian_eigenvalues=[radial, tangential],
        sensed_at_equilibrium=spacing < s_d,
        cutoff_force_jump=jump,
        max_force=_max_force(potential),
        equilibrium_energy=float(u[0]),
        stability=stability,
        stability_evidence=why,
    )
