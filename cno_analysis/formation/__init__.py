"""N-robot formation equilibria of (eq. 10), their Hessians, Fig. 3 and scalability.

Public index; the work is in the submodules:

- :mod:`.equilibrium`: Phi, its exact gradient and sparse Hessian from the CasADi model,
  multi-start local minimisation, spacing statistics, Hessian spectrum, pairs at the cut-off.
- :mod:`.closed_forms`: N = 2, N = 3 and alpha1 -> inf references.
- :mod:`.fig3`: the basin map of the paper's Fig. 3.
- :mod:`.scalability`: H-stability classification and spacing-vs-N curves.
- :mod:`.checks`: the ``formation`` and ``scalability`` sections of ``check``.
"""

from .checks import check_section, formation_section, scalability_section
from .closed_forms import n2_spacing, n3_spacing, pair_spacing_limit
from .equilibrium import (CONVERGED, NOT_CONVERGED, Equilibrium, cutoff_pairs, hessian_spectrum,
                          minimize_phi, phi_terms, solve_equilibrium, spacing_stats)
from .fig3 import basin_map
from .scalability import CATASTROPHIC, SCALABLE, h_stability, spacing_curve

__all__ = [
    "CONVERGED", "NOT_CONVERGED", "Equilibrium", "solve_equilibrium", "minimize_phi",
    "phi_terms", "spacing_stats", "hessian_spectrum", "cutoff_pairs",
    "n2_spacing", "n3_spacing", "pair_spacing_limit", "basin_map",
    "SCALABLE", "CATASTROPHIC", "h_stability", "spacing_curve",
    "check_section", "formation_section", "scalability_section",
]
