"""The ``tracking`` section of ``cno-analysis check`` (docs/interface.md s. 2): the verdicts on the
tracking analysis (:func:`cno_analysis.tracking.analyse_tracking`).

``tracking.certificate`` passes only on a validated certificate for exactly this loop;
``tracking.analytic`` holds the certified d against the exact pass-through worst case (exact
feed-forward); ``tracking.simulation`` holds the worst simulated lim sup rho against d;
``tracking.sampled_linear`` judges the ZOH linearisation of sampled control.
"""

from __future__ import annotations

from ..params import Params
from ..status import FAIL, INCONCLUSIVE, PASS, Check, CheckSection
from ..tracking.analysis import analyse_tracking

__all__ = ["SOUNDNESS_RTOL", "SOUNDNESS_ATOL", "TAIL_CONTRACTING", "TAIL_SETTLED",
           "ENVELOPE_TIGHTNESS", "simulation_check", "check_section"]

#: Relative excess of a simulated lim sup over d that is no contradiction (rtol 1e-8, tail estimate).
SOUNDNESS_RTOL = 1e-6
#: Absolute excess: ten times the witnesses' atol 1e-10, so rho = 9e-15 does not contradict d = 0.
SOUNDNESS_ATOL = 1e-9
#: d = 0: a run whose last half-tail max is at most this x the first half's is still decaying.
TAIL_CONTRACTING = 0.5
#: A run above d > 0 contradicts d only once settled: last half-tail max >= (1 - this) x first's.
TAIL_SETTLED = 1e-3
#: Exact feed-forward: d within 10 % above the exact pass-through worst case (the LP gets 1-7 %).
ENVELOPE_TIGHTNESS = 0.10


def simulation_check(sim: float, d: float, shrink: float | None, where: str) -> Check:
    """``tracking.simulation``: the worst simulated lim sup rho ``sim`` (found in ``where``)
    against the certified ``d``; ``shrink`` is that run's tail contraction (or None). A
    simulated value that is not a number decides nothing: inconclusive, never pass."""
    if not sim == sim:   # NaN
        return Check("tracking.simulation", INCONCLUSIVE,
                     f"worst simulated lim sup rho is not a number ({where}): the witnesses "
                     f"say nothing about d = {d:.6g}")
    ok = sim <= d * (1 + SOUNDNESS_RTOL) + SOUNDNESS_ATOL
    if not ok and d > 0.0 and shrink is not None and shrink < 1.0 - TAIL_SETTLED:
        # a tail still shrinking is a transient above the lim sup: it cannot contradict d
        return Check("tracking.simulation", INCONCLUSIVE,
                     f"worst simulated run ({where}) had not settled: rho over the last half of "
                     f"its tail is {shrink:.3g} x its first half's, so its tail maximum "
                     f"{sim:.6g} > d = {d:.6g} is a transient, not a lim sup")
    if not ok and d == 0.0 and shrink is not None and shrink <= TAIL_CONTRACTING:
        return Check("tracking.simulation", PASS,
                     f"worst simulated run ({where}) still decaying at its end: rho over the "
                     f"last half of its tail is at most {shrink:.3g} x its first half's (lim sup "
                     f"estimate {sim:.3g}), consistent with the certified d = 0 (rho -> 0)")
    if sim > 0:
        return Check("tracking.simulation", PASS if ok else FAIL,
                     f"worst simulated lim sup rho = {sim:.6g} ({where}) "
                     f"{'<=' if ok else '>'} certified d = {d:.6g}"
                     + (f"; ratio {d / sim:.3g}" if d > 0 else
                        f" (+ {SOUNDNESS_ATOL:g}, the witnesses' accuracy)"))
    return Check("tracking.simulation", PASS, f"simulated 0, d = {d:.6g}")


def check_section(params: Params, *, simulate: bool = True) -> CheckSection:
    """The ``tracking`` section of ``check`` and its checks (docs/interface.md s. 2).

    Parameters
    ----------
    params : Params
        A whole parameter set (``tracking`` and ``reference.max_speed`` = W).
    simulate : bool
        ``False`` (the sweep analysis ``tracking.analytic``) leaves out the adversary's
        simulated worst case and so the ``tracking.simulation`` check; every other number and
        check is the same computation.

    Returns
    -------
    CheckSection
        Key ``"tracking"``; checks ``tracking.certificate`` (the proved bounds d, delta of
        eq. 5), ``tracking.analytic`` (against the exact worst case, exact feed-forward) and
        ``tracking.simulation`` (the worst simulated lim sup rho <= d).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> [(c.name, c.status) for c in check_section(DEFAULT).checks]
    [('tracking.certificate', 'pass'), ('tracking.analytic', 'pass'), ('tracking.simulation', 'pass')]
    """
    a = analyse_tracking(params, simulate=simulate)
    cert = a.certificate
    W = params.reference.max_speed
    checks = []
    if a.applicable:
        checks.append(Check("tracking.certificate", INCONCLUSIVE,
                            "no certified bound for this parameter set: " + "; ".join(a.applicable)))
    elif cert.status == PASS:
        checks.append(Check("tracking.certificate", PASS,
                            f"lim sup rho <= d = {a.d:.6g}, lim sup |dphi| <= {a.delta:.6g} for "
                            f"every target with |u| <= {W:g}: {cert.message}"))
    else:
        checks.append(Check("tracking.certificate", INCONCLUSIVE, cert.message))
    if a.d is not None and params.tracking.feedforward == "exact":
        ref = a.analytic["passthrough_worst_d"]
        upper = ref * (1 + ENVELOPE_TIGHTNESS)
        ok = ref * (1 - SOUNDNESS_RTOL) <= a.d <= upper
        checks.append(Check("tracking.analytic", PASS if ok else FAIL,
                            f"certified d = {a.d:.6g} vs the exact worst case over every target "
                            f"(pass-through envelope, an ODE integration) {ref:.6g}: must lie in "
                            f"[{ref:.6g}, {upper:.6g}] (sound, and within "
                            f"{ENVELOPE_TIGHTNESS:.0%}); W/gamma = {a.analytic['exact_feedforward_d']:.6g} "
                            f"holds only if no target passes through the robot"))
    if a.worst is not None and a.d is not None:
        checks.append(simulation_check(a.worst.limsup_rho, a.d, a.worst.tail_contraction,
                                       a.worst.where))
    # the coupled loop is judged by formation.closed_loop; the small-gain numbers stay in the data
    if params.tracking.sample_period > 0 and "sampled_spectral_radius" in a.linearisation:
        rad = a.linearisation["sampled_spectral_radius"]
        checks.append(Check("tracking.sampled_linear", PASS if rad < 1 else FAIL,
                            f"ZOH linearisation at h = {params.tracking.sample_period:g}: "
                            f"spectral radius {rad:.4g} (largest stable h "
                            f"{a.linearisation.get('max_stable_sample_period')})"))
    return CheckSection("tracking", a.to_dict(), checks)
