"""Reference simulator of the CNO swarm (CONTRACT.md s. 3): the independent witness.

Public index; the work is in private modules, one job each: ``engine`` (the loop),
``backends`` / ``compiled`` / ``kernels`` / ``driver.c`` (the right-hand side, from the CasADi
model), ``neighbours``, ``references``, ``obstacles``, ``metrics``, ``outputs``,
``tolerances``. This package never imports :mod:`cno_analysis.certify`.
"""

from .engine import DIVERGED, OK, SimulationResult, simulate
from .outputs import write_outputs

__all__ = ["simulate", "write_outputs", "SimulationResult", "OK", "DIVERGED"]
