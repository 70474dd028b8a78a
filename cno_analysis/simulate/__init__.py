"""Reference simulator of the CNO swarm (docs/interface.md s. 3): the independent witness.

Public index; the work is in modules of one job each: ``loop`` (the run loop), ``initial``
(the start), ``frames`` (the recorded trajectory), ``ivp`` (the solve_ivp integrator),
``ordering`` (Morton order), ``host`` (thread count, garbage collector), ``result``,
``backends`` / ``compiled`` / ``kernels`` / ``driver.c`` (the right-hand side, from the CasADi
model; the neighbour search is in the C), ``neighbours`` (the same pairs in Python),
``references``, ``obstacles``, ``metrics``, ``progress``, ``tolerances``. This package imports
only the model and the plumbing, never the analyses or the report layer: a run's output folder
with its figures is written by :func:`cno_analysis.report.write_outputs`, and the RK4 step-size
diagnostic is :mod:`cno_analysis.scenario.step_stability`.
"""

from .loop import simulate
from .result import DIVERGED, OK, SimulationResult

__all__ = ["simulate", "SimulationResult", "OK", "DIVERGED"]
