"""``gather``: run ``check`` and the analysis behind each section of a report.

:func:`gather` returns a :class:`Report`: sections of text, tables and figures whose every
number comes from a result object of the toolkit; :mod:`.write` writes it (docs/interface.md
s. 4). A section whose analysis raised says so ("not available: ...") and shows no numbers.
"""

from __future__ import annotations

import os
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from .. import params as params_mod
from ..check import CheckResult, run_check
from ..interrupt import reraise_if_interrupted
from ..jsonio import json_safe
from ..params import Params, require_params
from ..progress import Progress, checked
from .context import Context
from .section import Section
from .sections_check import (section_audit, section_checks, section_pair, section_theorem1,
                             section_verdict)
from .sections_formation import section_formation, section_scalability
from .sections_scenario import section_paper_scenarios, section_repair, section_scenario
from .sections_tracking import section_tracking
from .sweep_section import check_sweep_dir, sweep_section

__all__ = ["REPORT_SCHEMA", "Report", "SECTION_BUILDERS", "gather"]

REPORT_SCHEMA = "cno-analysis/report/1"


@dataclass
class Report:
    """Everything a report shows: the check result, the sections and the rendered figures."""

    params: Any
    source: str | None
    check: CheckResult
    sections: list[Section]
    figures: dict[str, bytes]
    captions: dict[str, str]
    wall_time_s: float = 0.0

    @property
    def title(self) -> str:
        name = Path(self.source).stem if self.source else "default (paper's Fig. 5 set)"
        return f"cno-analysis report: {name}"

    def to_dict(self) -> dict:
        """The check object (docs/interface.md s. 2) plus a ``report`` key with every section."""
        out = self.check.to_dict()
        out["report"] = json_safe({
            "schema": REPORT_SCHEMA,
            "source": self.source,
            "parameters": params_mod.to_dict(self.params),
            "sections": {s.key: s.to_dict() for s in self.sections},
            "figures": {f"figures/{k}.png": self.captions.get(k, "") for k in self.figures},
        })
        return out


SECTION_BUILDERS: list[tuple[str, Callable[[Context], Section]]] = [
    ("verdict", section_verdict),
    ("nearest_passing_set", section_repair),
    ("audit", section_audit),
    ("pair", section_pair),
    ("theorem1", section_theorem1),
    ("formation", section_formation),
    ("scalability", section_scalability),
    ("scenario", section_scenario),
    ("tracking", section_tracking),
    ("paper_scenarios", section_paper_scenarios),
    ("checks", section_checks),
]


def gather(params: Params, *, source: str | None = None,
           progress: Progress | None = None, paper_scenarios: bool = True,
           sweep: str | os.PathLike | None = None) -> Report:
    """Run ``check`` and every section's analysis; return the :class:`Report` (nothing written).

    A section whose analysis raises is kept, marked not available, with the error as reason:
    the report never shows numbers an analysis did not produce.

    Parameters
    ----------
    params : Params
        A whole parameter set.
    source : str, optional
        The parameter file's path, shown in the report.
    progress : callable, optional
        Called with one line per step (``[3/9] pair``), and with the simulator's progress line
        (:class:`cno_analysis.progress.Update` messages) during the scenario's run; ``None`` is
        silent.
    paper_scenarios : bool
        ``False`` leaves out the runs of the paper's Fig. 4-6 scenarios with these gains (the
        section then says so).
    sweep : path, optional
        The output directory of a ``cno-analysis sweep`` to embed as the ``sweep`` section
        (:mod:`.sweep_section`; checked first).

    Returns
    -------
    Report
        ``check`` (the :class:`~cno_analysis.check.CheckResult`), ``sections``, ``figures``
        (name -> PNG bytes); ``to_dict()`` is report.json.

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.
    InputError
        ``sweep`` is not a sweep's output directory.
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> r = gather(DEFAULT, paper_scenarios=False)            # doctest: +SKIP
    >>> r.check.verdict, len(r.figures)                       # doctest: +SKIP
    ('fail', 12)
    """
    params = require_params(params)
    progress = checked(progress)
    builders = _builders(sweep)
    t0 = time.perf_counter()
    if progress:
        progress("running check")
    check = run_check(params)
    ctx = Context(params, check, progress)
    sections = _build_sections(ctx, builders, paper_scenarios)
    _note_missing(sections)
    return Report(params, source, check, sections, ctx.figures, ctx.captions,
                  time.perf_counter() - t0)


def _builders(sweep) -> list:
    """:data:`SECTION_BUILDERS`, with the ``sweep`` section (its directory checked first)
    before the check list, which stays last."""
    builders = list(SECTION_BUILDERS)
    if sweep is not None:
        sweep_dir = check_sweep_dir(sweep)
        builders.insert(len(builders) - 1,
                        ("sweep", lambda ctx: sweep_section(ctx, sweep_dir)))
    return builders


def _build_sections(ctx: Context, builders, paper_scenarios: bool) -> list[Section]:
    """Each builder's section in order; one that raises is kept, marked not available, with
    the error and where it was raised as the reason."""
    sections = []
    for i, (key, build) in enumerate(builders):
        ctx.say(f"[{i + 1}/{len(builders)}] {key}")
        if key == "paper_scenarios" and not paper_scenarios:
            sections.append(Section(key, "The paper's scenarios (Fig. 4-6) with these gains",
                                    available=False, reason="left out of this report "
                                    "(paper_scenarios=False)"))
            continue
        try:
            sections.append(build(ctx))
            reraise_if_interrupted()   # Ctrl-C swallowed by a fallback inside the analysis
        except Exception as exc:  # noqa: BLE001 - a failed analysis is shown, never invented
            reraise_if_interrupted()
            last = traceback.extract_tb(exc.__traceback__)[-1]
            sections.append(Section(key, key, available=False,
                                    reason=f"the analysis raised {type(exc).__name__}: {exc} "
                                           f"({last.filename.rsplit('/', 1)[-1]}:{last.lineno})"))
    return sections


def _note_missing(sections: list[Section]) -> None:
    """List the sections not available in the verdict section (text and data)."""
    missing = [f"{x.title} ({x.reason})" for x in sections if not x.available]
    if missing and sections and sections[0].key == "verdict":
        sections[0].text.append("Sections not available in this report: " + "; ".join(missing))
        sections[0].data["not_available"] = missing
