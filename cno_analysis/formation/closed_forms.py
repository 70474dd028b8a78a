"""Closed-form equilibria of (eq. 10) used as independent references (``proofs/formation.md``).

Write the force of (eq. 7) on i from j as f(d) = 2 A(|d|) d with::

    A(s) = (c_r / l_r) e^{-s^2/l_r} - (c_a / l_a) e^{-s^2/l_a}      (= -u'(s) / (2 s)).

With a fixed reference P_r and every pair sensed (s < s_d):

- N = 2, symmetric about P_r at distance s: s/2 = alpha1 * 2 A(s) s, so A(s) = 1 / (4 alpha1).
- N = 3, equilateral triangle of side s centred on P_r: F_i = 2 A(s) * 3 (P_i - P_r), so
  A(s) = 1 / (6 alpha1).
- alpha1 -> inf (no pull): A(s) = 0, i.e. the pair spacing r* of Theorem 1,
  r*^2 = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r).

A is typed out here on purpose: this module is the closed-form reference the CasADi-based solver
of :mod:`.equilibrium` is checked against, so it must not share the solver's code path.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

__all__ = ["A", "dA", "n2_spacing", "n3_spacing", "ring_spacing", "pair_spacing_limit"]


def A(s, potential):
    """A(s) = (c_r/l_r) e^{-s^2/l_r} - (c_a/l_a) e^{-s^2/l_a}; f(d) = 2 A(|d|) d (eq. 7)."""
    s = np.asarray(s, dtype=float)
    p = potential
    return p.c_r / p.l_r * np.exp(-s * s / p.l_r) - p.c_a / p.l_a * np.exp(-s * s / p.l_a)


def dA(s, potential):
    """dA/ds, by hand."""
    s = np.asarray(s, dtype=float)
    p = potential
    return (-2 * s * p.c_r / p.l_r ** 2 * np.exp(-s * s / p.l_r)
            + 2 * s * p.c_a / p.l_a ** 2 * np.exp(-s * s / p.l_a))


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


def n2_spacing(potential, alpha1: float) -> float | None:
    """Distance of two robots at rest under (eq. 10): the root of A(s) = 1/(4 alpha1).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> round(n2_spacing(DEFAULT.potential, 0.5), 6)   # Fig. 5 potential, alpha1 = 0.5
    0.450292
    """
    return ring_spacing(potential, 1.0 / (4.0 * alpha1))


def n3_spacing(potential, alpha1: float) -> float | None:
    """Side of the equilateral triangle of three robots at rest: the root of A(s) = 1/(6 alpha1)."""
    return ring_spacing(potential, 1.0 / (6.0 * alpha1))


def pair_spacing_limit(potential) -> float | None:
    """alpha1 -> inf limit: A(s) = 0, the closed form r* (Theorem 1, ``proofs/theorem1.md``)."""
    p = potential
    r2 = p.l_a * p.l_r * math.log(p.c_r * p.l_a / (p.c_a * p.l_r)) / (p.l_a - p.l_r)
    return math.sqrt(r2) if r2 > 0 else None
