"""``cno-analysis repair``: the nearest parameter set that passes ``check`` (issue 15).

Public index (the work lives in the submodules):

- :mod:`.fields` -- which fields may change, their names, the distance
- :mod:`.nlp` -- the CasADi/IPOPT problem built from the analyses' conditions
- :mod:`.search` -- the solve / verify-with-check / tighten loop, :func:`repair`
- :mod:`.toml_out` -- the repaired set as TOML with a comment per changed field

``cno_analysis.repair(params, free=..., ...)`` calls :func:`repair`: the module itself is
callable, so ``import cno_analysis.repair`` and ``cno_analysis.repair(...)`` both work.
"""

from __future__ import annotations

import sys
import types

from .fields import DEFAULT_FREE, REPAIRABLE, log_distance
from .search import RepairResult, repair
from .toml_out import repaired_toml

__all__ = ["DEFAULT_FREE", "REPAIRABLE", "RepairResult", "log_distance", "repair",
           "repaired_toml"]


class _CallableModule(types.ModuleType):
    """``cno_analysis.repair(...)`` is :func:`repair` (the issue's Python API)."""

    def __call__(self, *args, **kwargs):
        return repair(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
