"""The ``scalability`` section of ``cno-analysis check`` (docs/interface.md s. 2).

The H-stability classification of the pair potential (``scalable`` / ``catastrophic``,
:func:`cno_analysis.formation.scalability.h_stability`) with a short spacing-vs-N curve at the
configured alpha1 and s_d as evidence. A curve cut short by its budget (:data:`SCALABILITY_WORK`,
:data:`SCALABILITY_BUDGET_S`) makes ``scalability.curve`` ``inconclusive``, with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..formation import equilibrium as eqm
from ..formation import scalability as scl
from ..formation.budget import Budget
from ..params import Params, require_params
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection
from .formation_section import formation_section

__all__ = ["CHECK_NS", "SCALABILITY_WORK", "SCALABILITY_BUDGET_S", "scalability_section",
           "formation_and_scalability"]

#: Robot counts of the curve ``check`` computes (kept short: ``check`` must stay quick).
CHECK_NS = (2, 5, 10, 20, 30, 50)
#: Units of work of the curve, so which points converge is machine-independent (<= 5600 used).
SCALABILITY_WORK = 6000.0
#: CPU seconds behind the work count: binds only on a machine ~1.7x slower (the detail names it).
SCALABILITY_BUDGET_S = 6.0


def _curve_text(params: Params, curve, n_list, need: float, unsafe_n) -> tuple[str, str]:
    """The curve's evidence for the detail: the shrinking spacing and the first unsafe N."""
    f = params.formation
    pts = {p.n_robots: p for p in curve.points}
    small = pts[min(pts)]
    here = pts.get(f.n_robots)
    shrink = (f"; curve (one start per N, so its minimum at N = {f.n_robots} may differ from "
              f"the formation section's best of several): median nearest spacing "
              f"{small.median_nearest_spacing:.4g} at N = {small.n_robots}, "
              f"{here.median_nearest_spacing:.4g} at N = {f.n_robots}"
              if here and here.status == eqm.CONVERGED else "")
    unsafe = (f"; the first sampled N (of {', '.join(map(str, n_list))}) whose equilibrium is "
              f"below 2 robot_radius = {need:.3g}: N = {unsafe_n} (unsafe minima may exist at "
              f"smaller N)" if unsafe_n else "")
    return shrink, unsafe


def _h_stability_check(params: Params, h, n_list, shrink: str, unsafe: str, unsafe_n) -> Check:
    """``scalability.h_stability``: pass H-stable, fail catastrophic, else inconclusive."""
    status, verdict = scl.h_stability_status(h, params.potential.sensing_distance)
    if status == PASS:
        vacuous = (" (H-stability bounds the energy per robot from below; it does not keep "
                   "robots apart, and here they are too close from the smallest N on: see "
                   "formation.safe_separation)" if unsafe_n == min(n_list) else "")
        return Check("scalability.h_stability", PASS,
                     f"H-stable: {verdict}{shrink}{unsafe}{vacuous}")
    if status == FAIL:
        return Check("scalability.h_stability", FAIL,
                     f"catastrophic: {verdict}; the energy per robot is unbounded below, so "
                     f"spacing collapses as N grows{shrink}{unsafe}")
    return Check("scalability.h_stability", INCONCLUSIVE,
                 f"undetermined: {verdict}{shrink}{unsafe}")


def scalability_section(params: Params, ns: Sequence[int] = CHECK_NS) -> CheckSection:
    """The ``scalability`` section: H-stability verdict and a spacing-vs-N curve.

    Parameters
    ----------
    params : Params
        A whole parameter set.
    ns : sequence of int
        Robot counts of the curve (``formation.n_robots`` is added when <= 200).

    Returns
    -------
    CheckSection
        Key ``"scalability"``; ``scalability.h_stability``
        (:func:`~cno_analysis.formation.scalability.h_stability`) and, if an N did not
        converge, ``scalability.curve`` (inconclusive).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> s = scalability_section(DEFAULT.replace(formation={"n_robots": 3}), ns=(2, 3))
    >>> s.data["verdict"], [(c.name, c.status) for c in s.checks]  # Fig. 5: c_r l_r < c_a l_a
    ('catastrophic', [('scalability.h_stability', 'fail')])
    """
    params = require_params(params)
    f = params.formation
    h = scl.h_stability(params.potential)
    n_list = sorted(set(ns) | {f.n_robots}) if f.n_robots <= 200 else list(ns)
    curve = scl.spacing_curve(params.potential, f.alpha1, n_list,
                              reference=tuple(params.reference.position),
                              seed=params.scenario.seed,
                              budget=Budget(SCALABILITY_BUDGET_S, "scalability curve",
                                            work=SCALABILITY_WORK))
    need = 2.0 * f.robot_radius
    unsafe_n = curve.first_unsafe(need)
    data = {"h_stable": h.h_stable, "verdict": h.verdict, **{
        k: v for k, v in h.to_dict().items() if k not in ("h_stable", "verdict")},
        "curve": curve.to_dict(), "first_unsafe_n": unsafe_n,
        "spacing_exponent": curve.exponent}
    shrink, unsafe = _curve_text(params, curve, n_list, need, unsafe_n)
    checks = [_h_stability_check(params, h, n_list, shrink, unsafe, unsafe_n)]
    bad = [p for p in curve.points if p.status != eqm.CONVERGED]
    if bad:
        why = "; ".join(f"N = {p.n_robots}: {p.reason}" for p in bad[:3] if p.reason)
        checks.append(Check("scalability.curve", INCONCLUSIVE,
                            f"equilibria not converged for N = {[p.n_robots for p in bad]}"
                            + (f" ({why})" if why else "")))
    return CheckSection("scalability", data, checks)


def formation_and_scalability(params: Params) -> list[CheckSection]:
    """The ``formation`` section (without ``formation.closed_loop``) and the ``scalability`` one.

    Parameters
    ----------
    params : Params
        A whole parameter set.

    Returns
    -------
    list of CheckSection
        :func:`~.formation_section.formation_section` and :func:`scalability_section`.

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [s.key for s in formation_and_scalability(DEFAULT.replace(formation={"n_robots": 3}))]
    ['formation', 'scalability']
    """
    params = require_params(params)
    return [formation_section(params), scalability_section(params)]
