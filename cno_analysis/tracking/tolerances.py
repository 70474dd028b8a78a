"""Every tolerance of the tracking and certificate tests, named and justified in one place.

Module-level tolerances that the analyses themselves use live next to their code and are
re-exported here so the tests read them from one module:
``POLY_FIT_ATOL`` (error_dynamics), ``EQUILIBRIUM_ATOL`` (linear), ``MARGIN`` (certify.sos),
``LMI_MARGIN`` (certify.validate). The thresholds of the ``tracking`` verdicts
(``SOUNDNESS_RTOL``, ``TAIL_SETTLED``, ...) live beside the gate, in
:mod:`cno_analysis.check.tracking_section`.
"""

from __future__ import annotations

from ..certify.sos import MARGIN  # noqa: F401
from ..certify.validate import LMI_MARGIN  # noqa: F401
from .error_dynamics import POLY_FIT_ATOL  # noqa: F401
from .linear import EQUILIBRIUM_ATOL  # noqa: F401

#: CasADi vs the closed forms of proofs/tracking.md at one point: a few ulps of O(10) values
#: plus atan2/sqrt rounding; 1e-12 absolute.
CLOSED_FORM_ATOL = 1e-12
#: solve_ivp runs use rtol 1e-8 / atol 1e-10 (adversary._RTOL/_ATOL); a settled steady value
#: after 20 time constants agrees with the closed form to ~1e-7 relative (the transient
#: e^{-gamma t} and the lim sup tail estimate dominate): 1e-5 relative leaves 100x.
STEADY_RTOL = 1e-5
#: The fixed-step RK4 simulator (dt = 0.01, error ~ (k dt)^4 ~ 6e-6 per unit time) against the
#: closed forms: 1e-4 relative.
SIMULATOR_RTOL = 1e-4
#: The SOS bound is linear in W (scaling rho -> lam rho, u -> lam u); two independent solves
#: agree to the solver's accuracy (1e-8) times the golden-section spread of the rate: 2 %.
SCALING_RTOL = 0.02
