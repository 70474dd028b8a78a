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

__all__ = ["check_section", "analyse_tracking", "certified_bound"]


def check_section(params):
    """The ``tracking`` section of ``check`` (see :func:`cno_analysis.tracking.checks.check_section`)."""
    from .checks import check_section as _check_section

    return _check_section(params)


def analyse_tracking(params, **kwargs):
    """See :func:`cno_analysis.tracking.checks.analyse_tracking`."""
    from .checks import analyse_tracking as _analyse

    return _analyse(params, **kwargs)


def certified_bound(tracking, W):
    """See :func:`cno_analysis.tracking.checks.certified_bound`."""
    from .checks import certified_bound as _cb

    return _cb(tracking, W)
