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

Every submodule, and the names below, are imported on first attribute access, so
``import cno_analysis`` costs nothing: the command line's Ctrl-C handler
(:mod:`cno_analysis._entry`) is in place before any real import runs.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

__all__ = ["errors", "params", "status", "CnoError", "InputError", "ParameterError",
           "SimulationError", "SolverError", "DEFAULT", "Params", "load", "__version__"]

#: Submodules imported on first access (``cno_analysis.pair``), listed by ``dir(cno_analysis)``.
_LAZY = {"errors", "params", "status", "progress", "model", "audit", "pair", "check",
         "formation", "tracking", "certify", "simulate", "report", "testing", "prove", "cli",
         "closed_loop", "scenario", "schemas", "resources", "interrupt", "outdir",
         "repair", "sweep"}
#: Names re-exported from a submodule, also imported on first access.
_FROM = {"CnoError": "errors", "InputError": "errors", "ParameterError": "errors",
         "SimulationError": "errors", "SolverError": "errors", "DEFAULT": "params",
         "Params": "params", "load": "params"}


def __getattr__(name: str):
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    if name in _FROM:
        return getattr(importlib.import_module(f".{_FROM[name]}", __name__), name)
    raise AttributeError(f"module 'cno_analysis' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | _LAZY | set(_FROM))
