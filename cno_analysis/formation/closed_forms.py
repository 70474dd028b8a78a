"""Closed-form equilibria of (eq. 10) used as independent references (``proofs/formation.md``).

Write the force of (eq. 7) on i from j as f(d) = 2 A(|d|) d with::

    A(s) = (c_r / l_r) e^{-s^2/l_r} - (c_a / l_a) e^{-s^2/l_a}      (= -u'(s) / (2 s)).

With a fixed reference P_r and every pair sensed (s < s_d):

- N = 2, symmetric about P_r at distance s: s/2 = alpha1 * 2 A(s) s, so A(s) = 1 / (4 alpha1).
- N = 3, equilateral triangle of side s centred on P_r: F_i = 2 A(s) * 3 (P_i - P_r), so
  A(s) = 1 / (6 alpha1).
- alpha1 -> inf (no pull): A(s) = 0, i.e. the pair spacing r* of Theorem 1,
  r*^2 = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r).
- N = 4, square of side s centred on P_r, sides and diagonals sensed:
  A(s) + A(s sqrt 2) = 1 / (4 alpha1); with s < s_d <= s sqrt 2 (diagonals unsensed):
  A(s) = 1 / (4 alpha1).

On the cut-off (``proofs/formation.md`` s. 6), with J = 2 s_d A(s_d) the force magnitude that
switches off at s_d, a configuration with pairs at exactly s_d rests there with multipliers
nu (the force the rest of the formation presses each such pair together with) and is stable iff
0 < nu < J and its reduced Hessian is positive:

- N = 2 at distance s_d: nu = s_d / (2 alpha1), so the pair sits at s_d iff
  A(s_d) > 1/(4 alpha1) (repulsion just inside beats the pull) and alpha1 < inf (the pull
  brings it back from outside).
- N = 3, equilateral of side s_d: nu = s_d / (3 alpha1), rest iff A(s_d) > 1/(6 alpha1).
- N = 4, square with its diagonals on the cut-off (side s_d / sqrt 2, sensed):
  nu = (s_d / 2)(1/alpha1 - 4 A(s_d / sqrt 2)), rest iff 0 < nu < J.

A is typed out here on purpose: this module is the closed-form reference the CasADi-based solver
of :mod:`.equilibrium` is checked against, so it must not share the solver's code path.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..params import PotentialParams, require_section

__all__ = ["A", "dA", "n2_spacing", "n3_spacing", "ring_spacing", "pair_spacing_limit",
           "square_stationarity", "n2_rest_spacings", "n2_cutoff_multiplier",
           "n3_cutoff_multiplier", "n4_diagonal_cutoff_multiplier", "cutoff_jump"]


def A(s, potential):
    """A(s) = (c_r/l_r) e^{-s^2/l_r} - (c_a/l_a) e^{-s^2/l_a}; f(d) = 2 A(|d|) d (eq. 7)."""
    s = np.asarray(s, dtype=float)
    p = potential
    # a subnormal l_r (5e-324): c_r/l_r = inf times e^{-s^2/l_r} = 0 is NaN, which the root
    # search (_roots) reads as "no sign change"; the closed form is then simply not available
    with np.errstate(over="ignore", invalid="ignore"):
        return p.c_r / p.l_r * np.exp(-s * s / p.l_r) - p.c_a / p.l_a * np.exp(-s * s / p.l_a)


def dA(s, potential):
    """dA/ds, by hand."""
    s = np.asarray(s, dtype=float)
    p = potential
    # l * l, not l ** 2: a float power raises OverflowError past 1.3e154 (inf is what A gives)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return (-2 * s * p.c_r / (p.l_r * p.l_r) * np.exp(-s * s / p.l_r)
                + 2 * s * p.c_a / (p.l_a * p.l_a) * np.exp(-s * s / p.l_a))


def _roots(potential, level: float) -> list[float]:
    s_max = math.sqrt(700.0 * max(potential.l_a, potential.l_r))
    s = np.concatenate([[0.0], np.geomspace(1e-8, s_max, 20000)])
    g = A(s, potential) - level
    out = []
    for k in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]:
        out.append(brentq(lambda x: float(A(x, potential) - level), s[k], s[k + 1],
                          xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500))
    return out


def ring_spacing(potential, level: float) -> float | None:
    """The stable root of A(s) = level (A decreasing there), or ``None``.

    For the N = 2 and N = 3 configurations the radial stiffness is positive where A crosses the
    level from above; the sensing cut-off is required separately (s < s_d).
    """
    stable = [r for r in _roots(potential, level) if dA(r, potential) < 0]
    return stable[0] if stable else None


def n2_spacing(potential: PotentialParams, alpha1: float) -> float | None:
    """Distance of two robots at rest under (eq. 10): the root of A(s) = 1/(4 alpha1).

    At rest P_i = P_r + alpha1 F_i (eq. 10); for two robots symmetric about P_r at distance s
    the pair force (eq. 7) is f(d) = 2 A(s) d, so s/2 = alpha1 * 2 A(s) s (module docstring).

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section (its cut-off is ignored: see :func:`n2_rest_spacings`).
    alpha1 : float
        Formation gain of (eq. 10), > 0.

    Returns
    -------
    float or None
        The spacing, or ``None`` when A(s) = 1/(4 alpha1) has no root.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> round(n2_spacing(DEFAULT.potential, 0.5), 6)   # Fig. 5 potential, alpha1 = 0.5
    0.450292
    """
    require_section(potential, "potential")
    return ring_spacing(potential, 1.0 / (4.0 * alpha1))


def n3_spacing(potential: PotentialParams, alpha1: float) -> float | None:
    """Side of the equilateral triangle of three robots at rest: the root of A(s) = 1/(6 alpha1).

    Centred on P_r, F_i = 2 A(s) * 3 (P_i - P_r) (eq. 7), and the rest condition of (eq. 10)
    P_i - P_r = alpha1 F_i gives A(s) = 1/(6 alpha1) (module docstring).

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section (cut-off ignored).
    alpha1 : float
        Formation gain of (eq. 10), > 0.

    Returns
    -------
    float or None
        The side, or ``None`` when there is no root.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> s2, s3 = n2_spacing(DEFAULT.potential, 0.5), n3_spacing(DEFAULT.potential, 0.5)
    >>> round(s3, 6), s3 > s2      # a triangle is pulled less tightly than a pair
    (0.466188, True)
    """
    require_section(potential, "potential")
    return ring_spacing(potential, 1.0 / (6.0 * alpha1))


def pair_spacing_limit(potential: PotentialParams) -> float | None:
    """alpha1 -> inf limit: A(s) = 0, the closed form r* (Theorem 1, ``proofs/theorem1.md``).

    Parameters
    ----------
    potential : PotentialParams
        The ``[potential]`` section.

    Returns
    -------
    float or None
        r*^2 = l_a l_r ln(c_r l_a/(c_a l_r))/(l_a - l_r) when positive, else ``None``.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> round(pair_spacing_limit(DEFAULT.potential), 6)   # = cno_analysis.pair's r*
    0.505809
    >>> round(n2_spacing(DEFAULT.potential, 1e9), 6)       # alpha1 -> inf approaches it
    0.505809
    """
    p = require_section(potential, "potential")
    r2 = p.l_a * p.l_r * math.log(p.c_r * p.l_a / (p.c_a * p.l_r)) / (p.l_a - p.l_r)
    return math.sqrt(r2) if r2 > 0 else None


def square_stationarity(s, potential, alpha1: float) -> float:
    """Residual of the N = 4 square of side ``s`` centred on P_r: 4 alpha1 (A(s) + A_d) - 1,
    A_d = A(s sqrt 2) when the diagonal is sensed (s sqrt 2 < s_d), else 0."""
    diag = s * math.sqrt(2.0)
    a_d = float(A(diag, potential)) if diag < potential.sensing_distance else 0.0
    return 4.0 * alpha1 * (float(A(s, potential)) + a_d) - 1.0


def cutoff_jump(potential) -> float:
    """J = 2 s_d A(s_d) = -u'(s_d): the pair force magnitude that switches off at s_d."""
    s_d = potential.sensing_distance
    return 2.0 * s_d * float(A(s_d, potential))


def n2_cutoff_multiplier(potential, alpha1: float) -> float:
    """nu of the pair resting at s_d: the pull on each robot, (s_d / 2) / alpha1."""
    return potential.sensing_distance / (2.0 * alpha1)


def n3_cutoff_multiplier(potential, alpha1: float) -> float:
    """nu of each side of the triangle of side s_d: the pull s_d / (sqrt 3 alpha1) balanced by two
    sides at 30 degrees, nu sqrt 3."""
    return potential.sensing_distance / (3.0 * alpha1)


def n4_diagonal_cutoff_multiplier(potential, alpha1: float) -> float:
    """nu of each diagonal of the square whose diagonals rest at s_d (sides s_d / sqrt 2, sensed):
    the pull R / alpha1 minus the sides' repulsion 4 A(s) R, R = s_d / 2."""
    s_d = potential.sensing_distance
    return 0.5 * s_d * (1.0 / alpha1 - 4.0 * float(A(s_d / math.sqrt(2.0), potential)))


def n2_rest_spacings(potential, alpha1: float) -> list[tuple[float, str]]:
    """Every stable rest distance of two robots under (eq. 10), with its kind.

    Interior: s < s_d with A(s) = 1/(4 alpha1) and A'(s) < 0 (radial stiffness of Phi
    proportional to -A'). On the cut-off: s = s_d when alpha1 < inf and A(s_d) > 1/(4 alpha1),
    i.e. 0 < nu = s_d/(2 alpha1) < J (the tangential direction is the rotation about P_r and
    the translation costs the pull 1/alpha1 > 0). Stacked robots (s = 0) are not listed.
    """
    level = 1.0 / (4.0 * alpha1)
    s_d = potential.sensing_distance
    out = [(r, "interior") for r in _roots(potential, level)
           if r < s_d and float(dA(r, potential)) < 0]
    if math.isfinite(s_d) and math.isfinite(alpha1) and float(A(s_d, potential)) > level:
        out.append((s_d, "on-cutoff"))
    return out
