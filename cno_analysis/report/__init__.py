"""Figures and report writers. matplotlib is imported only inside this package.

Public index (the work is in the submodules):

- :func:`build_report` -- gather every analysis of a parameter set and write report.html,
  report.md, report.json and figures/ (``cno-analysis report``)
- :func:`gather` / :func:`write_report` -- the two halves of it; :class:`Report`, :class:`Section`
- :mod:`.figures` -- the analysis figures; :mod:`.sim_figures` -- figures of a simulation run
- :mod:`.regenerate` -- ``python -m cno_analysis.report.regenerate`` rebuilds ``reports/``
"""

from .build import Report, Section, build_report, gather, write_report

__all__ = ["Report", "Section", "build_report", "gather", "write_report"]
