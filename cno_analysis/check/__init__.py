"""``cno-analysis check``: run every analysis that applies and combine them into one verdict.

Each analysis contributes a :class:`~cno_analysis.status.CheckSection` through a section
function listed in :data:`PROVIDERS`; the section modules beside this one turn an analysis's
result into JSON data and verdicts. A provider that raises is recorded as an ``inconclusive``
check: the gate never says ``pass`` on an analysis that did not finish (docs/interface.md s. 2).
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass, field
from collections.abc import Sequence
from typing import Any, Callable

from . import (audit_section, formation_section, pair_section, scalability_section,
               scenario_section, tracking_section)
from ..interrupt import reraise_if_interrupted
from ..jsonio import json_safe
from ..params import Params, require_params
from ..progress import Progress, checked
from ..status import INCONCLUSIVE, Check, CheckSection, combine

__all__ = ["SCHEMA", "PROVIDERS", "CONTRACT_KEYS", "CheckResult", "run_check",
           "unfinished_section"]

SCHEMA = "cno-analysis/check/1"

#: Analyses in the order their sections appear: (name, Params -> CheckSection | list of them,
#: the section keys it produces). Providers are independent, so one that raises cannot keep
#: another's checks (say the N-independent scalability verdict) out of the gate.
PROVIDERS: list[tuple[str, Callable[[Params], Any], tuple[str, ...]]] = [
    ("audit", audit_section.section, ("audit",)),
    ("pair", pair_section.pair_section, ("pair",)),
    ("theorem1", pair_section.theorem1_section, ("theorem1",)),
    ("tracking", tracking_section.check_section, ("tracking",)),
    ("formation", formation_section.check_section, ("formation",)),  # + formation.closed_loop
    ("scalability", scalability_section.scalability_section, ("scalability",)),
    ("scenario", scenario_section.section, ("scenario",)),   # the file's own run
]

#: Providers that take ``workers`` (their runs are independent and seeded).
PARALLEL_PROVIDERS = frozenset({"scenario"})

#: The keys docs/interface.md s. 2 gives each section; a section whose analysis did not finish still
#: carries them (null) plus ``error``, so a consumer never meets a missing contract key.
CONTRACT_KEYS: dict[str, tuple[str, ...]] = {
    "audit": ("eq6_matches_eq7",),
    "pair": ("exists", "spacing", "stable", "hessian_eigenvalues", "sensed_at_equilibrium"),
    "theorem1": ("printed", "derived"),
    "formation": ("n_robots", "min_spacing", "mean_nearest_spacing", "stable",
                  "safe_separation"),
    "scalability": ("h_stable", "verdict"),
    "tracking": ("d", "delta", "method"),
}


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
        return json_safe(out)


def run_check(params: Params, providers: Sequence[tuple] | None = None,
              progress: Progress | None = None, workers: int = 1) -> CheckResult:
    """Run every provider on ``params`` and combine the checks into one verdict.

    A provider that raises contributes an ``inconclusive`` check named after it, with the error
    in its detail, so an internal failure can never turn into ``pass``. The verdict is ``pass``
    only when every check passes, ``fail`` when one fails, else ``inconclusive``
    (:func:`cno_analysis.status.combine`).

    Parameters
    ----------
    params : Params
        A whole parameter set (:func:`cno_analysis.params.load`).
    providers : sequence of (name, function) or (name, function, keys), optional
        The analyses to run, in order; default :data:`PROVIDERS` (all of them: audit, pair,
        theorem1, tracking, formation, scalability, scenario). ``keys`` names the JSON
        sections a provider fills, written as nulls with the error if it raises.
    progress : callable, optional
        Called with one line (``[2/7] pair ...``) before each analysis; ``None`` is silent.
    workers : int
        Processes for the scenario's seeded runs (:data:`PARALLEL_PROVIDERS`); no number of
        the result depends on it.

    Returns
    -------
    CheckResult
        ``verdict``, ``checks`` (name, status, detail), ``sections``; ``to_dict()`` is the
        ``check --json`` document (``cno_analysis/schemas/check.json``).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> quick = [p for p in PROVIDERS if p[0] in ("audit", "theorem1")]
    >>> lines = []
    >>> r = run_check(DEFAULT, providers=quick, progress=lines.append)
    >>> r.verdict, lines
    ('pass', ['[1/2] audit ...', '[2/2] theorem1 ...'])
    """
    params = require_params(params)
    progress = checked(progress)
    checks: list[Check] = []
    sections: dict[str, dict] = {}
    todo = PROVIDERS if providers is None else providers
    for i, entry in enumerate(todo, start=1):
        name, provider = entry[0], entry[1]
        keys = entry[2] if len(entry) > 2 else ()
        if progress is not None:
            progress(f"[{i}/{len(todo)}] {name} ...")
        try:
            produced = (provider(params, workers=workers) if name in PARALLEL_PROVIDERS
                        else provider(params))
        except Exception as exc:  # noqa: BLE001 - any failure must surface as inconclusive
            reraise_if_interrupted()
            last = traceback.extract_tb(exc.__traceback__)[-1]
            why = (f"analysis did not finish: {type(exc).__name__}: {exc} "
                   f"({last.filename.rsplit('/', 1)[-1]}:{last.lineno})")
            checks.append(Check(name, INCONCLUSIVE, why))
            for key in keys:
                sections[key] = unfinished_section(key, params, why)
            continue
        # an analysis may have swallowed Ctrl-C inside a fallback (except Exception): honour it
        reraise_if_interrupted()
        for section in produced if isinstance(produced, list) else [produced]:
            assert isinstance(section, CheckSection), f"{name} must return CheckSection"
            sections[section.key] = section.data
            checks.extend(section.checks)
    return CheckResult(verdict=combine(c.status for c in checks), checks=checks,
                       sections=sections)


def unfinished_section(key: str, params: Params, why: str) -> dict:
    """The data of section ``key`` whose analysis did not finish (docs/interface.md s. 2).

    Parameters
    ----------
    key : str
        The section's key (``"pair"``, ``"formation"``, ...).
    params : Params
        The parameter set the analysis ran on.
    why : str
        The error, stored as ``error``.

    Returns
    -------
    dict
        The contract keys of :data:`CONTRACT_KEYS` as null (``formation.n_robots`` is known)
        and ``error``.

    Raises
    ------
    AttributeError
        ``key`` is ``"formation"`` and ``params`` has no ``formation`` section.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> unfinished_section("theorem1", DEFAULT, "timed out")
    {'printed': None, 'derived': None, 'error': 'timed out'}
    """
    data: dict[str, Any] = {k: None for k in CONTRACT_KEYS.get(key, ())}
    if key == "formation":
        data["n_robots"] = params.formation.n_robots
    data["error"] = why
    return data
