"""The pair spacing r* by CasADi's Newton rootfinder on the symbolic radial gradient (eq. 7).

Newton starts in a sign-change bracket found on a grid, never from the closed form
(:mod:`.closed_form`), which is the reference it is checked against.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model import numeric as num
from ..model import symbolic as sym
from ..params import PotentialParams, require_section

__all__ = ["ROOT_ABSTOL", "RootResult", "sign_change_bracket", "rootfinder_spacing"]

#: Newton stops at a rescaled |u'(r)/r| below this times max(c/l): ~100 ulps of the terms' size.
ROOT_ABSTOL = 1e-14


@dataclass(frozen=True)
class RootResult:
    """Outcome of the rootfinder: ``status`` is ``"found"``, ``"none"`` (no sign change of u'/r
    on (0, r_max]) or ``"failed"`` (the solver did not converge)."""

    status: str
    spacing: float | None
    residual: float | None
    message: str


@functools.lru_cache(maxsize=4)
def _unit_grid(n: int) -> np.ndarray:
    """n points log-spaced on [1e-7, 1] (scaled by r_max per call: geomspace per call cost
    ~0.2 ms a point in a sweep)."""
    g = np.geomspace(1e-7, 1.0, n)
    g.setflags(write=False)
    return g


def sign_change_bracket(potential, r_max: float, n_grid: int = 4000
                        ) -> tuple[float, float] | None:
    """The first grid interval of (0, r_max] where u'(r)/r changes sign, or ``None``."""
    # g(r) = u'(r)/r is continuous on (0, inf) and has the same roots as u' there; in s = r^2 it is
    # a difference of two exponentials, so it has at most one root and a grid cannot skip a pair.
    r = r_max * _unit_grid(n_grid)
    _, du, _ = num.radial(r, potential)
    g = du / r
    idx = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]
    if idx.size == 0:
        return None
    i = int(idx[0])
    return float(r[i]), float(r[i + 1])


@functools.cache
def _residual() -> ca.Function:
    """g(log r; theta, l_max, scale) = u'(r)/r e^{r^2/l_max} / scale, built once per process:
    the potential is an input, not constants folded into a Function built per call (which cost
    ~1 ms), and so is the scale max(c_a/l_a, c_r/l_r), so that one absolute tolerance on g
    serves every potential and the Newton solver is built once."""
    r = ca.SX.sym("r")
    theta = ca.SX.sym("potential", 4)
    l_max = ca.SX.sym("l_max")
    scale = ca.SX.sym("scale")
    _, du, _ = sym.radial_profile()(r, theta)
    # Solve in s = log r so Newton cannot step to r <= 0, and rescale by the slower Gaussian
    # e^{-r^2/max(l)} so the residual stays O(c/l) however far out r* lies.
    s = ca.SX.sym("s")
    g = ca.substitute(du / r * ca.exp(r ** 2 / l_max) / scale, r, ca.exp(s))
    return ca.Function("radial_gradient_residual", [s, ca.vertcat(theta, l_max, scale)], [g],
                       ["log_r", "potential_l_max_scale"], ["g"])


@functools.cache
def _solver() -> ca.Function:
    # |g| <= ROOT_ABSTOL on the scaled residual: |u'(r)/r e^{r^2/l_max}| <= ROOT_ABSTOL scale
    return ca.rootfinder("pair_spacing", "newton", _residual(),
                         {"abstol": ROOT_ABSTOL, "max_iter": 100, "error_on_fail": False})


#: CasADi Functions keep one evaluation memory: calls from two threads must not interleave.
_SOLVER_LOCK = threading.Lock()


def rootfinder_spacing(potential: PotentialParams) -> RootResult:
    """r* by CasADi's Newton rootfinder on the symbolic radial gradient u'(r)/r (eq. 7).

    The search range is r^2 <= 700 max(l_a, l_r): beyond it both Gaussians are below e^{-700}, at
    the edge of double-precision underflow, and u' has no sign left to change. Newton starts
    in a sign-change bracket found on a grid, never from the closed form.

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section.

    Returns
    -------
    RootResult
        ``status`` ``"found"`` (with ``spacing`` and the ``residual``), ``"none"`` (no sign
        change: no equilibrium) or ``"failed"`` (Newton did not converge in the bracket).

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> r = rootfinder_spacing(DEFAULT.potential)
    >>> r.status, round(r.spacing, 6)
    ('found', 0.505809)
    """
    require_section(potential, "potential")
    theta = num.theta(potential)
    r_max = math.sqrt(700.0 * max(potential.l_a, potential.l_r))
    bracket = sign_change_bracket(potential, r_max)
    if bracket is None:
        return RootResult("none", None, None, f"u'(r)/r has no sign change on (0, {r_max:.3g}]")
    l_max = max(potential.l_a, potential.l_r)
    scale = max(potential.c_a / potential.l_a, potential.c_r / potential.l_r)
    p = np.append(theta, [l_max, scale])
    s0 = math.log(0.5 * (bracket[0] + bracket[1]))
    with _SOLVER_LOCK:
        solver = _solver()
        s_star = float(solver(s0, p))
        stats = solver.stats()
        res = abs(float(_residual()(s_star, p))) * scale
    ok = stats.get("success", False)
    r_star = math.exp(s_star)
    inside = bracket[0] * 0.5 <= r_star <= bracket[1] * 2.0
    if not ok or not math.isfinite(r_star) or not inside:
        return RootResult("failed", None, res,
                          f"Newton did not converge inside the bracket {bracket} "
                          f"(return status {stats.get('return_status')})")
    return RootResult("found", r_star, res, "converged")
