"""Figures and report writers. matplotlib is imported only inside this package.

Public index (the work is in the submodules, each imported on first use, PEP 562):

- :func:`build_report` -- gather every analysis of a parameter set and write report.html,
  report.md, report.json and figures/ (``cno-analysis report``)
- :func:`gather` / :func:`write_report` -- the two halves of it (:mod:`.assemble`, :mod:`.write`;
  the sections in ``sections_*``); :class:`Report`, :class:`Section`
- :func:`write_outputs` -- a simulation run's output folder (``cno-analysis simulate --out``)
- :mod:`.figures` -- the analysis figures; :mod:`.sim_figures` -- figures of a simulation run
- :mod:`.regenerate` -- ``python -m cno_analysis.report.regenerate`` rebuilds ``reports/``
"""

from __future__ import annotations

import importlib

__all__ = ["Report", "Section", "build_report", "gather", "write_report", "write_outputs"]

_WHERE = {"Report": "assemble", "Section": "section", "build_report": "write",
          "gather": "assemble", "write_report": "write", "write_outputs": "run_outputs"}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
