"""N-robot formation equilibria of (eq. 10), their Hessians, Fig. 3 and scalability.

Public index; the work is in the submodules, one method each:

- :mod:`.phi`: Phi, its exact gradient and sparse Hessian from the CasADi model, and the
  continuous energy Phi_c (pair energies shifted by -u(s_d)).
- :mod:`.local`: one local solve (L-BFGS, shifted Newton, the smooth active set).
- :mod:`.cutoff`: rest points with pairs on the sensing cut-off (KKT active set, multipliers,
  one-sided stability), and the pairs near the cut-off.
- :mod:`.search`: diverse starts, basin hopping and the stop rule of the multi-start search.
- :mod:`.spectrum`: Hessian inertia (dense, shift-invert Lanczos, LDL^T); :mod:`.stats`.
- :mod:`.budget`: the wall-clock budget every iterative stage obeys.
- :mod:`.equilibrium`: the lowest stable rest formation and its evidence.
- :mod:`.closed_forms`: N = 2, 3, 4 (with and without the cut-off) and alpha1 -> inf references.
- :mod:`.fig3`: the basin map of the paper's Fig. 3.
- :mod:`.scalability`: H-stability classification and spacing-vs-N curves.
- :mod:`.resting`: the rest formation and its evidence, which ``check`` judges
  (:mod:`cno_analysis.check.formation_section`).
"""

from .closed_forms import n2_spacing, n3_spacing, pair_spacing_limit
from .equilibrium import (CONVERGED, NOT_CONVERGED, Equilibrium, cutoff_pairs, hessian_spectrum,
                          minimize_phi, phi_terms, solve_equilibrium, spacing_stats)
from .fig3 import basin_map
from .resting import RestingFormation, resting_formation
from .scalability import CATASTROPHIC, SCALABLE, h_stability, spacing_curve

__all__ = [
    "CONVERGED", "NOT_CONVERGED", "Equilibrium", "solve_equilibrium", "minimize_phi",
    "phi_terms", "spacing_stats", "hessian_spectrum", "cutoff_pairs",
    "n2_spacing", "n3_spacing", "pair_spacing_limit", "basin_map",
    "SCALABLE", "CATASTROPHIC", "h_stability", "spacing_curve",
    "RestingFormation", "resting_formation",
]
