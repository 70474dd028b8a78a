"""Test helpers for users' own pytest suites: does a simulation respect the certified bound?

::

    from cno_analysis.testing.bounds import assert_tracking_bound_holds
    assert_tracking_bound_holds(my_params)      # raises AssertionError with the numbers

The bound is the SOS-certified ultimate bound of (eq. 5) for |dP_r/dt| <= reference.max_speed
(:func:`cno_analysis.tracking.certified_bound`); for more than one robot it is the formation
bound of the small-gain condition (:mod:`cno_analysis.tracking.coupled`) when that condition
holds. A scenario for which no certified bound applies raises :class:`ValueError` (never a
silent pass).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

import numpy as np

from ..params import Params, require_params

if TYPE_CHECKING:
    from ..simulate import SimulationResult

__all__ = ["TRACKING_BOUND_RTOL", "certified_tracking_bound", "assert_tracking_bound_holds"]

#: Slack on the comparison: the simulator's fixed-step RK4 error at the default dt = 0.01
#: (~1e-6 relative on rho) and the lim sup estimated from a finite run; 1e-3 relative.
TRACKING_BOUND_RTOL = 1e-3


def certified_tracking_bound(params: Params) -> tuple[float, str]:
    """(d, how) for ``params``: the certified ultimate bound d of (eq. 5) on rho.

    One robot: the SOS / envelope certificate of :func:`cno_analysis.tracking.certified_bound`;
    several: the formation small-gain bound of :mod:`cno_analysis.tracking.coupled`.

    Parameters
    ----------
    params : Params
        A whole parameter set.

    Returns
    -------
    (float, str)
        d and how it was obtained.

    Raises
    ------
    ValueError
        No certified bound applies (saturation, sampling, obstacles, no certificate, or the
        small-gain condition fails).
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> d, how = certified_tracking_bound(DEFAULT.replace(formation={"n_robots": 1}))
    >>> round(d, 4), how
    (0.2612, 'single robot, SOS certificate d = 0.261214')
    """
    params = require_params(params)
    from ..tracking import coupled
    from ..tracking.analysis import certified_bound

    tr = params.tracking
    if math.isfinite(tr.v_max) or math.isfinite(tr.w_max) or tr.sample_period > 0:
        raise ValueError("no certified bound: the certificate covers the continuous, "
                         "unsaturated law (tracking.v_max = w_max = inf, sample_period = 0)")
    if params.obstacles:
        raise ValueError("no certified bound with obstacles (the obstacle term of eq. 10 is "
                         "not covered)")
    W = params.reference.max_speed
    cert = certified_bound(tr, W)
    if cert.status != "pass":
        raise ValueError(f"no certified bound: {cert.message}")
    n = params.formation.n_robots
    if n == 1:
        return cert.d, f"single robot, SOS certificate d = {cert.d:.6g}"
    sg = coupled.small_gain(params, cert.d / W if W > 0 else 1.0 / tr.gamma)
    if not sg.holds:
        raise ValueError(f"no certified bound for {n} robots: the small-gain condition fails "
                         f"(loop gain {sg.loop_gain:.4g} >= 1)")
    return sg.d, f"{n} robots, small-gain bound d = {sg.d:.6g} (loop gain {sg.loop_gain:.3g})"


def assert_tracking_bound_holds(params: Params, *,
                                reference: Callable[[float], tuple[np.ndarray, np.ndarray]]
                                | None = None,
                                result: SimulationResult | None = None, tail: float = 0.1,
                                rtol: float = TRACKING_BOUND_RTOL) -> dict:
    """Simulate ``params`` and assert max rho over the last ``tail`` of the run <= d (1 + rtol).

    Parameters
    ----------
    params : Params
        A scenario (docs/interface.md s. 3).
    reference : callable, optional
        ``t -> (P_r, P_r_dot)`` passed to the simulator; its speed must stay within
        ``reference.max_speed`` (checked at the recorded times).
    result : SimulationResult, optional
        Use this run instead of simulating.
    tail : float
        Fraction of the run, at its end, over which max rho is taken.
    rtol : float
        Relative slack on d (:data:`TRACKING_BOUND_RTOL`: the integrator's error).

    Returns
    -------
    dict
        ``d``, ``how``, ``max_rho_tail``, ``max_reference_speed``.

    Raises
    ------
    AssertionError
        The simulated error exceeds the certified bound (with both numbers).
    ValueError
        No certified bound applies, the reference is faster than ``reference.max_speed``, or
        the simulation diverged.

    Examples
    --------
    One robot behind a line at V = 1 settles at rho = V/gamma = 0.2 (docs/simulator.md):

    >>> from cno_analysis.params import DEFAULT
    >>> p = DEFAULT.replace(formation={"n_robots": 1}, scenario={"duration": 5.0},
    ...                     reference={"type": "line", "velocity": [1.0, 0.0]})
    >>> r = assert_tracking_bound_holds(p)
    >>> round(r["max_rho_tail"], 4), round(r["d"], 4)
    (0.2, 0.2612)
    """
    from ..simulate import simulate
    from ..simulate.references import from_params

    d, how = certified_tracking_bound(params)
    if result is None:
        result = simulate(params, reference=reference)
    if result.status != "ok":
        raise ValueError(f"simulation did not finish: {result.message}")
    ref = reference if reference is not None else from_params(params.reference)
    speeds = np.array([np.linalg.norm(ref(float(t))[1]) for t in result.t])
    W = params.reference.max_speed
    if speeds.max() > W * (1 + 1e-12) + 1e-12:
        raise ValueError(f"the reference reaches speed {speeds.max():.6g} > reference.max_speed "
                         f"= {W:g}: the bound does not apply")
    rho = np.linalg.norm(result.desired - result.state[:, :, :2], axis=2)
    t = result.t
    mask = t >= t[-1] - tail * (t[-1] - t[0])
    worst = float(rho[mask].max())
    info = {"d": d, "how": how, "max_rho_tail": worst, "max_reference_speed": float(speeds.max())}
    if worst > d * (1 + rtol):
        raise AssertionError(f"simulated tracking error {worst:.6g} over the last {tail:.0%} of "
                             f"the run exceeds the certified bound d = {d:.6g} ({how})")
    return info
