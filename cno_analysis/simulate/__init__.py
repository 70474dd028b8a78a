"""Reference simulator of the CNO swarm (CONTRACT.md s. 3): the independent witness.

Public index; the work is in private modules, one job each: ``engine`` (the loop),
``backends`` / ``compiled`` / ``kernels`` / ``driver.c`` (the right-hand side, from the CasADi
model; the neighbour search is in the C), ``neighbours`` (the same pairs in Python),
``references``, ``obstacles``, ``metrics``, ``progress``, ``outputs``, ``tolerances``. This
package imports only the model, never the analyses (certify, formation, closed_loop,
tracking); the RK4 step-size diagnostic is :mod:`cno_analysis.step_stability`.
"""

from .engine import DIVERGED, OK, SimulationResult, simulate
from .outputs import write_outputs

__all__ = ["simulate", "write_outputs", "SimulationResult", "OK", "DIVERGED"]
