"""Tracking-loop verification: the ultimate bounds of (eq. 5) for the law (eq. 4).

Public index (the work is in the submodules, each imported on first use, PEP 562):

- :func:`certified_bound` -- the proved bounds (d, delta) of (eq. 5); :class:`TrackingBound`
- :func:`analyse_tracking` -- every tracking analysis of a parameter set; :class:`TrackingAnalysis`
- :func:`lmi_bounds` -- invariant-ellipsoid bounds of the linearised error system
- :mod:`.error_dynamics` -- rho', dphi' and the robot-frame error from the CasADi model, and the
  polynomial data for the SOS certificate;
- :mod:`.bounds` -- closed forms (W/gamma, V/gamma, V/sqrt(gamma^2 + Omega^2), the circle without
  feed-forward);
- :mod:`.linear` -- linearisation about steady motions (python-control), ZOH sampled data and
  the largest stable sample period;
- :mod:`.adversary` -- worst simulated lim sup rho over lines, circles and adversarial targets;
- :mod:`.coupled` -- the formation small-gain condition and the Fig. 4 horizon bound d(T);
- :mod:`.analysis` -- all of them for one parameter set (the ``tracking`` section of ``check``
  judges it: :mod:`cno_analysis.check.tracking_section`).

Heavy dependencies (cvxpy) load only when a certificate is requested.
"""

from __future__ import annotations

import importlib

__all__ = ["analyse_tracking", "certified_bound", "TrackingAnalysis", "TrackingBound"]

_WHERE = {"analyse_tracking": "analysis", "certified_bound": "analysis", "lmi_bounds": "analysis",
          "TrackingAnalysis": "analysis", "TrackingBound": "analysis"}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
