"""``cno-analysis check``: run every analysis that applies and combine them into one verdict.

Each analysis module contributes a :class:`~cno_analysis.status.CheckSection` through a
``check_section(params)`` function listed in :data:`PROVIDERS`. A provider that raises is
recorded as an ``inconclusive`` check: the gate never says ``pass`` on an analysis that did not
finish (CONTRACT.md s. 2).
"""

from __future__ import annotations

import math
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable

from . import audit, pair
from . import closed_loop, tracking
from .params import Params
from .status import INCONCLUSIVE, Check, CheckSection, combine

__all__ = ["SCHEMA", "PROVIDERS", "CheckResult", "run_check"]

SCHEMA = "cno-analysis/check/1"

#: Analyses in the order their sections appear. Each maps Params -> CheckSection | list[CheckSection].
PROVIDERS: list[tuple[str, Callable[[Params], Any]]] = [
    ("audit", audit.check_section),
    ("pair", pair.check_section),
    ("theorem1", pair.theorem1_check_section),
    ("tracking", tracking.check_section),
    ("formation", closed_loop.check_section),  # formation + scalability + formation.closed_loop
]


@dataclass
class CheckResult:
    """The verdict of ``check`` and everything behind it."""

    verdict: str
    checks: list[Check]
    sections: dict[str, dict] = field(default_factory=dict)

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"schema": SCHEMA, "verdict": self.verdict,
                               "checks": [c.to_dict() for c in self.checks]}
        out.update(self.sections)
        return _json_safe(out)


def _json_safe(obj):
    """Replace non-finite floats by strings so the JSON stays standard ("inf", "nan")."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def run_check(params: Params, providers=None, progress=None) -> CheckResult:
    """Run every provider on ``params`` and combine the checks into one verdict.

    A provider that raises contributes an ``inconclusive`` check named after it, with the error
    in its detail, so an internal failure can never turn into ``pass``. ``progress``, when
    given, is called with one line before each analysis.
    """
    checks: list[Check] = []
    sections: dict[str, dict] = {}
    todo = PROVIDERS if providers is None else providers
    for i, (name, provider) in enumerate(todo, start=1):
        if progress is not None:
            progress(f"[{i}/{len(todo)}] {name} ...")
        try:
            produced = provider(params)
        except Exception as exc:  # noqa: BLE001 - any failure must surface as inconclusive
            last = traceback.extract_tb(exc.__traceback__)[-1]
            checks.append(Check(name, INCONCLUSIVE,
                                f"analysis did not finish: {type(exc).__name__}: {exc} "
                                f"({last.filename.rsplit('/', 1)[-1]}:{last.lineno})"))
            continue
        for section in produced if isinstance(produced, list) else [produced]:
            assert isinstance(section, CheckSection), f"{name} must return CheckSection"
            sections[section.key] = section.data
            checks.extend(section.checks)
    return CheckResult(verdict=combine(c.status for c in checks), checks=checks,
                       sections=sections)
