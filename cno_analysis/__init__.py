"""cno-analysis: formal analysis and verification of the CNO swarm-formation controller.

Public index (the work lives in the submodules):

- :mod:`cno_analysis.params` -- parameter sets, ``load``, ``DEFAULT`` (the paper's Fig. 5 set)
- :mod:`cno_analysis.model` -- the CasADi model of (eq. 3, 4, 6, 7, 10)
- :mod:`cno_analysis.audit` -- eq. 6 vs eq. 7
- :mod:`cno_analysis.pair` -- pair equilibrium, Hessian, Theorem 1
- :mod:`cno_analysis.check` -- ``run_check``: every analysis, one verdict
- :mod:`cno_analysis.testing` -- assertions for users' own test suites
- :mod:`cno_analysis.repair` -- ``repair(params, free=...)``: the nearest set that passes ``check``
- :mod:`cno_analysis.schemas` -- JSON Schemas of the commands' JSON output (docs/interface.md)

Heavy submodules are imported on first attribute access, so ``import cno_analysis`` stays cheap.
"""

from __future__ import annotations

import importlib

from . import errors, params, status
from .errors import CnoError, InputError, ParameterError, SimulationError, SolverError
from .params import DEFAULT, Params, load

__version__ = "0.1.0"

__all__ = ["errors", "params", "status", "CnoError", "InputError", "ParameterError",
           "SimulationError", "SolverError", "DEFAULT", "Params", "load", "__version__"]

#: Submodules imported on first access (``cno_analysis.pair``), listed by ``dir(cno_analysis)``.
_LAZY = {"model", "audit", "pair", "check", "formation", "tracking", "certify", "simulate",
         "report", "testing", "prove", "cli", "closed_loop", "scenario_check", "schemas",
         "resources", "interrupt", "outdir", "repair", "sweep"}


def __getattr__(name):
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'cno_analysis' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | _LAZY)
