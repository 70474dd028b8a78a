"""Tracking-loop verification: the ultimate bounds of (eq. 5) for the law (eq. 4).

Public index (the work is in the submodules):

- :mod:`.error_dynamics` - rho', dphi' and the robot-frame error from the CasADi model, and the
  polynomial data for the SOS certificate;
- :mod:`.bounds` - closed forms (W/gamma, V/gamma, V/sqrt(gamma^2 + Omega^2), the circle without
  feed-forward);
- :mod:`.linear` - linearisation about steady motions (python-control), ZOH sampled data and
  the largest stable sample period;
- :mod:`.adversary` - worst simulated lim sup rho over lines, circles and adversarial targets;
- :mod:`.coupled` - the formation small-gain condition and the Fig. 4 horizon bound d(T);
- :mod:`.checks` - the ``tracking`` section of ``check``.

Heavy dependencies (cvxpy) load only when a certificate is requested.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

__all__ = ["check_section", "analyse_tracking", "certified_bound"]

if TYPE_CHECKING:
    from ..params import Params, TrackingParams
    from ..status import CheckSection
    from .checks import TrackingAnalysis, TrackingBound


def check_section(params: Params) -> CheckSection:
    """The ``tracking`` section of ``check`` (docs/interface.md s. 2).

    Parameters
    ----------
    params : Params
        A whole parameter set (``tracking`` and ``reference.max_speed`` = W).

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

    See :func:`cno_analysis.tracking.checks.check_section`.
    """
    from .checks import check_section as _check_section
    return _check_section(params)


def analyse_tracking(params: Params, *, simulate: bool = True) -> TrackingAnalysis:
    """Every tracking analysis of ``params``: certificate, closed forms, linearisation, LMI,
    adversarial simulation, the formation small-gain condition and the Fig. 4 horizon.

    Parameters
    ----------
    params : Params
        A whole parameter set.
    simulate : bool
        Run the adversarial simulations (the worst simulated lim sup rho).

    Returns
    -------
    TrackingAnalysis
        ``d``, ``delta`` (eq. 5; ``None`` when not certified for this set), ``certificate``
        (:func:`certified_bound`), ``analytic``, ``linearisation``, ``lmi``, ``worst``, ...

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> a = analyse_tracking(DEFAULT, simulate=False)
    >>> round(a.d, 4), round(a.analytic["exact_feedforward_d"], 4)   # d >= W/gamma = 0.2
    (0.2612, 0.2)

    See :func:`cno_analysis.tracking.checks.analyse_tracking`.
    """
    from .checks import analyse_tracking as _analyse
    return _analyse(params, simulate=simulate)


def certified_bound(tracking: TrackingParams, W: float) -> TrackingBound:
    """The proved ultimate bounds (d, delta) of (eq. 5) for every target with |dP_d/dt| <= W.

    Parameters
    ----------
    tracking : TrackingParams
        The ``[tracking]`` section (``params.tracking``), not a whole ``Params``.
    W : float
        ``reference.max_speed``, >= 0.

    Returns
    -------
    TrackingBound
        ``status`` is ``pass`` only for a certificate proved for exactly this problem.

    Raises
    ------
    ParameterError
        A wrong section type or a bad W, naming the field (``tracking``,
        ``reference.max_speed``).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> b = certified_bound(DEFAULT.tracking, 1.0)
    >>> b.status, round(b.d, 4)
    ('pass', 0.2612)
    >>> certified_bound(DEFAULT, 1.0)                     # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    cno_analysis.errors.ParameterError: tracking: must be the [tracking] section ...

    See :func:`cno_analysis.tracking.checks.certified_bound`.
    """
    from .checks import certified_bound as _cb
    return _cb(tracking, W)
