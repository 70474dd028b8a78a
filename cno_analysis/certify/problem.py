"""The tracking problem a certificate is about, taken from the parameter set being checked.

A certificate is never its own witness of what it proves: W, the feed-forward variant and the
gains come from here, i.e. from the user's ``[tracking]`` section and
``reference.max_speed``, and the dynamics from the CasADi model (:mod:`cno_analysis.model.polar`).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

from ..errors import ParameterError

__all__ = ["TrackingProblem", "tracking_problem"]


@dataclass(frozen=True)
class TrackingProblem:
    """One robot under the law (eq. 4) chasing any target with |dP_d/dt| <= W.

    Attributes
    ----------
    k, gamma : float
        Gains of (eq. 4), > 0.
    feedforward : str
        ``"exact"`` (w = k dphi + dphi_d/dt) or ``"none"`` (w = k dphi).
    W : float
        Bound on the target speed, >= 0 and finite.
    """

    k: float
    gamma: float
    feedforward: str
    W: float

    @property
    def flag(self) -> float:
        """The law's ``feedforward`` input: 1.0 (exact) or 0.0 (none)."""
        return 1.0 if self.feedforward == "exact" else 0.0

    def unit(self) -> "TrackingProblem":
        """The same problem with W = 1 (every bound is W times the unit bound: the error
        dynamics are invariant under rho -> lam rho, u -> lam u)."""
        return TrackingProblem(self.k, self.gamma, self.feedforward, 1.0)

    def digest(self) -> str:
        """A hash of the exact inputs (floats by their bit patterns)."""
        h = hashlib.sha256()
        for x in (self.k, self.gamma, self.W):
            h.update(float(x).hex().encode())
            h.update(b"\0")
        h.update(self.feedforward.encode())
        return h.hexdigest()


def tracking_problem(tracking, W) -> TrackingProblem:
    """Validate ``tracking`` (a ``TrackingParams`` section) and ``W`` and build the problem.

    Raises
    ------
    ParameterError
        Naming the field as the TOML loader does: ``tracking`` when a whole ``Params`` or
        anything else is passed, ``tracking.k`` / ``tracking.gamma`` / ``tracking.feedforward``
        for bad values, ``reference.max_speed`` for a W that is negative, not finite or not a
        number.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> tracking_problem(DEFAULT.tracking, 1.0).flag
    1.0
    >>> tracking_problem(DEFAULT.tracking, -1.0)
    Traceback (most recent call last):
    ...
    cno_analysis.errors.ParameterError: reference.max_speed: must be a finite number >= 0, got -1.0
    """
    from ..params import TrackingParams

    if not isinstance(tracking, TrackingParams):
        raise ParameterError("tracking", type(tracking).__name__,
                             "must be the [tracking] section (a TrackingParams), e.g. params.tracking")
    if isinstance(W, bool) or not isinstance(W, (int, float)) or not math.isfinite(W) or W < 0:
        raise ParameterError("reference.max_speed", W, "must be a finite number >= 0")
    for name in ("k", "gamma"):
        v = getattr(tracking, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v)
                                                                          and v > 0):
            raise ParameterError(f"tracking.{name}", v, "must be a finite number > 0")
    if tracking.feedforward not in ("exact", "none"):
        raise ParameterError("tracking.feedforward", tracking.feedforward,
                             "must be one of 'exact', 'none'")
    return TrackingProblem(float(tracking.k), float(tracking.gamma), tracking.feedforward,
                           float(W))
