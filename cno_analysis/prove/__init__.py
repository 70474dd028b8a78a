"""``cno-analysis prove``: run every claim script under ``proofs/`` and collect one verdict each.

Each claim of the paper has a stable id (``proofs/claims.md``) and one script,
``proofs/claim_<id>.py``, that recomputes its evidence with the toolkit's own analyses and prints
one JSON object (docs/interface.md s. 5)::

    {"id": str, "statement": str, "verdict": str, "condition": str | null, "evidence": {...}}

Verdicts form a small vocabulary (:data:`VERDICTS`):

``holds``
    the claim is true as stated, on validated evidence;
``holds-under``
    true under the stated ``condition`` (which the paper does not state, or states differently);
``refuted``
    false; ``evidence["counterexample"]`` holds a case anyone can rerun;
``inconclusive``
    the evidence does not decide it (an analysis that has not landed, did not converge, or whose
    certificate did not re-check). Never promoted to ``holds``.

A script that crashes, times out or prints something that is not a verdict is recorded as
``inconclusive`` with the failure in its evidence, and ``prove`` exits 1 ("exit 0 when every
script ran").
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..jsonio import dumps, json_safe
from ..progress import Progress, checked

__all__ = [
    "SCHEMA",
    "HOLDS",
    "HOLDS_UNDER",
    "REFUTED",
    "INCONCLUSIVE",
    "VERDICTS",
    "SCRIPT_TIMEOUT_S",
    "ClaimVerdict",
    "ProveResult",
    "proofs_dir",
    "claim_ids",
    "claim_scripts",
    "run_claim_script",
    "run_all",
    "emit",
    "unavailable",
    "format_table",
]

SCHEMA = "cno-analysis/prove/1"

HOLDS = "holds"
HOLDS_UNDER = "holds-under"
REFUTED = "refuted"
INCONCLUSIVE = "inconclusive"
VERDICTS = (HOLDS, HOLDS_UNDER, REFUTED, INCONCLUSIVE)

#: Wall-clock limit per claim script. The slowest scripts run short simulations and
#: equilibrium sweeps of a few seconds; a script that needs minutes is broken, not thorough.
SCRIPT_TIMEOUT_S = 300.0


@dataclass(frozen=True)
class ClaimVerdict:
    """The verdict on one claim of the paper.

    Parameters
    ----------
    id : str
        Stable id from ``proofs/claims.md``.
    statement : str
        The claim, as the paper makes it (with its equation or section).
    verdict : str
        One of :data:`VERDICTS`.
    condition : str or None
        Required (and only allowed) for ``holds-under``.
    evidence : dict
        The numbers behind the verdict; ``evidence["counterexample"]`` is required for
        ``refuted``; ``evidence["reason"]`` is required for ``inconclusive``.
    summary : str
        One line for people.

    Raises
    ------
    ValueError
        A verdict outside :data:`VERDICTS`, or a verdict without what it must carry.

    Examples
    --------
    >>> ClaimVerdict("x", "a claim", "holds-under", "l_a > l_r", {"n": 1}).verdict
    'holds-under'
    """

    id: str
    statement: str
    verdict: str
    condition: str | None
    evidence: dict = field(default_factory=dict)
    summary: str = ""

    def __post_init__(self):
        if self.verdict not in VERDICTS:
            raise ValueError(f"`verdict` must be one of {VERDICTS}, got {self.verdict!r}")
        if (self.verdict == HOLDS_UNDER) != bool(self.condition):
            raise ValueError(f"claim {self.id!r}: `condition` is required for {HOLDS_UNDER!r} "
                             f"and only for it (verdict {self.verdict!r}, condition "
                             f"{self.condition!r})")
        if self.verdict == REFUTED and "counterexample" not in self.evidence:
            raise ValueError(f"claim {self.id!r}: a refutation needs evidence['counterexample']")
        if self.verdict == INCONCLUSIVE and "reason" not in self.evidence:
            raise ValueError(f"claim {self.id!r}: inconclusive needs evidence['reason']")

    def to_dict(self) -> dict:
        return json_safe({"id": self.id, "statement": self.statement, "verdict": self.verdict,
                          "condition": self.condition, "evidence": self.evidence,
                          "summary": self.summary})

    @classmethod
    def from_dict(cls, d: dict) -> "ClaimVerdict":
        """Rebuild (and so re-validate) a verdict from a script's JSON."""
        if not isinstance(d, dict):
            raise ValueError(f"a verdict must be a JSON object, got {type(d).__name__}")
        missing = [k for k in ("id", "statement", "verdict", "condition", "evidence") if k not in d]
        if missing:
            raise ValueError(f"verdict JSON lacks {missing}")
        return cls(d["id"], d["statement"], d["verdict"], d["condition"], d["evidence"],
                   d.get("summary", ""))


def unavailable(claim_id: str, statement: str, reason: str, **evidence: Any) -> ClaimVerdict:
    """An ``inconclusive`` verdict for a claim whose analysis is missing or did not finish.

    Parameters
    ----------
    claim_id, statement : str
        As in :class:`ClaimVerdict`.
    reason : str
        Why nothing was decided (``evidence["reason"]``).
    **evidence
        Further numbers to keep.

    Returns
    -------
    ClaimVerdict
        ``verdict == "inconclusive"``.

    Raises
    ------
    Nothing of its own (an inconclusive verdict with a reason is always valid).

    Examples
    --------
    >>> unavailable("fig3_final_point", "(Fig. 3)", "no solver").summary
    'inconclusive: no solver'
    """
    return ClaimVerdict(claim_id, statement, INCONCLUSIVE, None, {"reason": reason, **evidence},
                        summary=f"inconclusive: {reason}")


def emit(verdict: ClaimVerdict) -> None:
    """Print ``verdict`` as the one JSON object a claim script writes on stdout.

    Parameters
    ----------
    verdict : ClaimVerdict

    Returns
    -------
    None

    Raises
    ------
    TypeError
        The evidence holds an object JSON cannot carry (after
        :func:`cno_analysis.jsonio.json_safe`).

    Examples
    --------
    >>> emit(unavailable("x", "s", "why"))                    # doctest: +ELLIPSIS
    {
      "id": "x",
      "statement": "s",
      "verdict": "inconclusive",
    ...
    """
    print(dumps(verdict.to_dict()))


# ----------------------------------------------------------------------------- discovery


def proofs_dir() -> Path:
    """The ``proofs/`` directory: the source tree's in a checkout, else the copy a wheel
    ships (:func:`cno_analysis.resources.proofs_dir`).

    Parameters
    ----------
    None

    Returns
    -------
    Path
        A directory holding ``claims.md`` and the ``claim_<id>.py`` scripts.

    Raises
    ------
    InputError
        Neither exists (an install without its package data).

    Examples
    --------
    >>> (proofs_dir() / "claims.md").is_file()
    True
    """
    from ..resources import proofs_dir as located

    return located()


_ID_LINE = re.compile(r"^##+\s+`([a-z0-9_]+)`", re.MULTILINE)


def claim_ids(directory: Path | None = None) -> list[str]:
    """Claim ids in the order ``claims.md`` lists them (headings ``## `id` ...``).

    Parameters
    ----------
    directory : Path, optional
        Default :func:`proofs_dir`.

    Returns
    -------
    list of str

    Raises
    ------
    InputError
        There is no ``claims.md`` (a checkout or an install without ``proofs/``).

    Examples
    --------
    >>> "theorem1" in claim_ids()
    True
    """
    from ..errors import InputError

    d = directory or proofs_dir()
    try:
        text = (d / "claims.md").read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{d}/claims.md: cannot read the list of claims ({exc.strerror}); "
                         "reinstall cno-analysis (a wheel ships proofs/)") from None
    return _ID_LINE.findall(text)


def claim_scripts(directory: Path | None = None) -> dict[str, Path]:
    """``{id: path}`` of every ``claim_<id>.py``, in ``claims.md`` order, then any others.

    Parameters
    ----------
    directory : Path, optional
        Default :func:`proofs_dir`.

    Returns
    -------
    dict of str to Path

    Raises
    ------
    InputError
        There is no ``claims.md``.

    Examples
    --------
    >>> claim_scripts()["theorem1"].name
    'claim_theorem1.py'
    """
    d = directory or proofs_dir()
    found = {p.stem[len("claim_"):]: p for p in sorted(d.glob("claim_*.py"))}
    order = [i for i in claim_ids(d) if i in found] + sorted(set(found) - set(claim_ids(d)))
    return {i: found[i] for i in order}


# ----------------------------------------------------------------------------- running


@dataclass(frozen=True)
class ScriptRun:
    """One claim script's run: whether it ran cleanly, its verdict and its cost."""

    id: str
    ran: bool
    verdict: ClaimVerdict
    wall_time_s: float
    message: str


def run_claim_script(path: Path, timeout: float = SCRIPT_TIMEOUT_S) -> ScriptRun:
    """Run one claim script in a fresh interpreter and parse its verdict.

    A failure of any kind gives ``ran=False`` and an ``inconclusive`` verdict naming it.

    Parameters
    ----------
    path : Path
        A ``claim_<id>.py`` that prints one :class:`ClaimVerdict` as JSON (:func:`emit`).
    timeout : float
        Seconds before the script is stopped (then inconclusive).

    Returns
    -------
    ScriptRun
        ``id``, ``ran``, ``verdict``, ``wall_time_s``, ``message``.

    Raises
    ------
    KeyboardInterrupt
        Only an interrupt propagates; every failure of the script is a result.

    Examples
    --------
    >>> import tempfile
    >>> script = Path(tempfile.mkdtemp()) / "claim_broken.py"
    >>> _ = script.write_text("raise SystemExit(3)\\n")
    >>> run = run_claim_script(script)
    >>> run.ran, run.verdict.verdict, run.message                     # doctest: +ELLIPSIS
    (False, 'inconclusive', ...)
    """
    path = Path(path)
    cid = path.stem[len("claim_"):]
    t0 = time.perf_counter()
    env = dict(os.environ, PYTHONHASHSEED="0", MPLBACKEND="Agg")
    try:
        proc = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                              timeout=timeout, env=env, cwd=str(path.parent.parent))
    except subprocess.TimeoutExpired:
        dt = time.perf_counter() - t0
        v = unavailable(cid, "(script timed out)", f"{path.name} exceeded {timeout:g} s")
        return ScriptRun(cid, False, v, dt, "timeout")
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no stderr)"])[-1]
        v = unavailable(cid, "(script failed)", f"{path.name} exited {proc.returncode}: {tail}")
        return ScriptRun(cid, False, v, dt, tail)
    try:
        verdict = ClaimVerdict.from_dict(json.loads(proc.stdout))
    except (ValueError, json.JSONDecodeError) as exc:
        v = unavailable(cid, "(bad output)", f"{path.name} printed no valid verdict: {exc}")
        return ScriptRun(cid, False, v, dt, str(exc))
    if verdict.id != cid:
        v = unavailable(cid, verdict.statement,
                        f"{path.name} reported id {verdict.id!r}, expected {cid!r}")
        return ScriptRun(cid, False, v, dt, "id mismatch")
    return ScriptRun(cid, True, verdict, dt, "ok")


@dataclass
class ProveResult:
    """Every claim's verdict; ``all_ran`` is False when any script failed to run."""

    runs: list[ScriptRun]

    @property
    def all_ran(self) -> bool:
        return all(r.ran for r in self.runs)

    @property
    def claims(self) -> list[ClaimVerdict]:
        return [r.verdict for r in self.runs]

    def by_id(self) -> dict[str, ClaimVerdict]:
        return {r.id: r.verdict for r in self.runs}

    def to_dict(self) -> dict:
        return {"schema": SCHEMA, "claims": [c.to_dict() for c in self.claims]}


def run_all(directory: Path | None = None, *, jobs: int = 2,
            progress: Progress | None = None,
            timeout: float = SCRIPT_TIMEOUT_S) -> ProveResult:
    """Run every claim script (``jobs`` at a time) and return the verdicts in claims.md order.

    Parameters
    ----------
    directory : Path, optional
        Where the scripts are (default :func:`proofs_dir`).
    jobs : int
        Scripts run concurrently (each is its own process).
    progress : callable, optional
        Called with one line per finished script (``[3/14] theorem1: holds-under (1.2 s)``);
        ``None`` is silent.
    timeout : float
        Per script, see :func:`run_claim_script`.

    Returns
    -------
    ProveResult
        ``runs``, ``claims``, ``all_ran``; ``to_dict()`` is the ``prove --json`` document.
        A claim listed in ``claims.md`` without its script is ``inconclusive``.

    Raises
    ------
    InputError
        There is no ``claims.md``.
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    A directory with one claim (the real one, ``proofs_dir()``, takes about a minute):

    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = (d / "claims.md").write_text("## `demo` a claim\\n")
    >>> _ = (d / "claim_demo.py").write_text(
    ...     "from cno_analysis.prove import ClaimVerdict, emit\\n"
    ...     "emit(ClaimVerdict('demo', 'a claim', 'holds', None, {'n': 1}))\\n")
    >>> lines = []
    >>> r = run_all(d, progress=lines.append)
    >>> r.all_ran, [c.verdict for c in r.claims], lines[0]          # doctest: +ELLIPSIS
    (True, ['holds'], '[1/1] demo: holds (... s)')
    """
    progress = checked(progress)
    scripts = claim_scripts(directory)
    # a claim listed in claims.md without its script still gets a verdict: inconclusive
    listed = claim_ids(directory or proofs_dir())
    items = [(cid, scripts.get(cid)) for cid in listed] + [
        (cid, path) for cid, path in scripts.items() if cid not in listed]
    done = [0]

    def one(item):
        cid, path = item
        if path is None:
            v = unavailable(cid, "(no script)", f"proofs/claim_{cid}.py is missing")
            run = ScriptRun(cid, False, v, 0.0, "missing script")
        else:
            run = run_claim_script(path, timeout)
        done[0] += 1
        if progress is not None:
            progress(f"[{done[0]}/{len(items)}] {cid}: {run.verdict.verdict} "
                     f"({run.wall_time_s:.1f} s)")
        return run

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        runs = list(pool.map(one, items))
    return ProveResult(runs)


def format_table(result: ProveResult) -> str:
    """Human-readable list of verdicts: id, verdict, and the condition or summary.

    Parameters
    ----------
    result : ProveResult
        From :func:`run_all`.

    Returns
    -------
    str
        What ``cno-analysis prove`` prints.

    Raises
    ------
    Nothing of its own.

    Examples
    --------
    >>> run = ScriptRun("x", True, unavailable("x", "s", "why"), 0.1, "")
    >>> print(format_table(ProveResult([run])))
    claim  verdict       why
    -------------------------------------------------------------
    x      inconclusive  inconclusive: why
    <BLANKLINE>
    0 holds, 0 holds-under, 0 refuted, 1 inconclusive
    """
    width = max([len(r.id) for r in result.runs] + [5])
    vw = max(len(v) for v in VERDICTS)
    lines = [f"{'claim'.ljust(width)}  {'verdict'.ljust(vw)}  why", "-" * (width + vw + 44)]
    for r in result.runs:
        c = r.verdict
        why = c.summary or ""
        if c.verdict == HOLDS_UNDER:
            why = f"under {c.condition}" + (f": {why}" if why else "")
        lines.append(f"{r.id.ljust(width)}  {c.verdict.ljust(vw)}  {why}")
    counts = {v: sum(c.verdict == v for c in result.claims) for v in VERDICTS}
    lines.append("")
    lines.append(", ".join(f"{n} {v}" for v, n in counts.items()) +
                 ("" if result.all_ran else "; SOME SCRIPTS DID NOT RUN"))
    return "\n".join(lines)
