"""Two robots under the pair potential: equilibrium spacing, its stability, and Theorem 1.

The pair energy (eq. 6-7, repulsive sign as in eq. 7) is u(r) = c_r e^{-r^2/l_r} - c_a e^{-r^2/l_a};
its stationary distance r* > 0 has a closed form (``proofs/theorem1.md``)::

    r*^2 = l_a l_r ln(c_r l_a / (c_a l_r)) / (l_a - l_r).

The closed form is the reference; the toolkit's figure is the CasADi rootfinder on the symbolic
gradient, started from a sign-change bracket found on a grid, never from the closed form.

- :mod:`.closed_form` - r* in closed form, to a few ulps over the float range;
- :mod:`.rootfinder` - r* by CasADi's Newton rootfinder;
- :mod:`.stability` - the pair Hessian and the sign of u''(r*) beyond its error bound;
- :mod:`.analysis` - :func:`analyse_pair`, all of it for one potential;
- :mod:`.theorem` - Theorem 1's printed condition against the derived one.

The verdicts on these results are the gate's (:mod:`cno_analysis.check.pair_section`).
"""

from __future__ import annotations

from .analysis import PairAnalysis, analyse_pair
from .closed_form import closed_form_spacing
from .rootfinder import RootResult, rootfinder_spacing
from .stability import pair_hessian
from .theorem import Theorem1Result, theorem1

__all__ = [
    "PairAnalysis",
    "RootResult",
    "Theorem1Result",
    "closed_form_spacing",
    "rootfinder_spacing",
    "pair_hessian",
    "analyse_pair",
    "theorem1",
]
