"""Checking an output directory (``--out``) before any work is done.

``report`` replaces its output directory whole, so it must refuse any directory that holds
something other than an earlier report; ``simulate`` replaces its files one by one, so any
writable directory will do. Both commands call :func:`check_output_dir` before computing
anything, so a bad ``--out`` fails at once, not after the whole run.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .errors import InputError

__all__ = ["check_output_dir", "is_report_dir", "current_umask", "REPORT_FILES_SCHEMA"]

#: ``schema`` of the ``report.json`` that marks a directory as written by ``report``.
REPORT_FILES_SCHEMA = "cno-analysis/check/1"

_KINDS = ("report", "simulate")


def current_umask() -> int:
    """The process's umask, read without changing it where the OS allows."""
    # /proc avoids the set-and-restore of os.umask, which is racy with other threads
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def is_report_dir(path) -> bool:
    """True when ``path/report.json`` is a ``report`` output: a JSON object with ``schema``
    ``cno-analysis/check/1`` and a ``report`` key."""
    try:
        with open(Path(path) / "report.json", encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):  # missing, unreadable, not UTF-8 or not JSON
        return False
    return (isinstance(data, dict) and data.get("schema") == REPORT_FILES_SCHEMA
            and "report" in data)


def _writable(path: Path) -> bool:
    # W and X: creating or renaming an entry needs both on the directory
    kw = {"effective_ids": True} if os.access in os.supports_effective_ids else {}
    return os.access(path, os.W_OK | os.X_OK, **kw)


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _inside(child: Path, parent: Path) -> bool:
    return child == parent or parent in child.parents


def check_output_dir(path, *, kind: str, inputs=(), option: str = "--out") -> Path:
    """Refuse an unusable output directory before any work; return it resolved.

    Parameters
    ----------
    path : str or path
        The output directory as given (it need not exist).
    kind : {"report", "simulate"}
        ``"report"`` replaces the directory whole, so it must be new, empty or an earlier
        report, must not be the current directory or one of its ancestors and must not hold any
        of ``inputs``. ``"simulate"`` replaces files one by one: any writable directory will do.
    inputs : iterable of path
        Files the run reads (the parameter file).
    option : str
        Name used in messages (the CLI option; the API passes its argument's name).

    Raises
    ------
    InputError
        The path is empty, is not a directory, cannot be written, or (``"report"``) would
        delete something that is not an earlier report.
    """
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
    raw = os.fspath(path) if path is not None else ""
    if isinstance(raw, bytes):
        raw = os.fsdecode(raw)

    def refuse(rule: str):
        return InputError(f"{option} {raw!r}: {rule}")

    if raw == "":
        raise refuse("must not be empty (give a directory)")
    out = Path(raw).resolve()
    if out.exists() and not out.is_dir():
        raise refuse("exists and is not a directory")
    if out.exists():
        if not _writable(out):
            raise refuse("the directory is not writable")
    else:
        anc = _nearest_existing(out.parent)
        if not anc.is_dir():
            raise refuse(f"{str(anc)!r} exists and is not a directory")
        if not _writable(anc):
            raise refuse(f"cannot create it: {str(anc)!r} is not writable")
    if kind == "simulate":
        return out

    # report: the directory is renamed away and deleted, its parent receives the new one
    if out.exists() and not _writable(out.parent):
        raise refuse(f"cannot replace it: its parent {str(out.parent)!r} is not writable")
    cwd = Path.cwd().resolve()
    if _inside(cwd, out):
        raise refuse("is the current directory or one of its ancestors; the report replaces "
                     "its output directory whole, so give an empty or new directory")
    for f in inputs or ():
        if f is None or os.fspath(f) == "":
            continue
        # both spellings: a symlinked input is deleted with the directory that holds the link
        for cand in {Path(os.path.abspath(f)), Path(f).resolve()}:
            if _inside(cand, out):
                raise refuse(f"holds the input file {os.fspath(f)!r}; the report replaces its "
                             "output directory whole, so give an empty or new directory")
    if out.exists():
        try:
            entries = sorted(e.name for e in out.iterdir())
        except OSError as exc:
            raise refuse(f"cannot list the directory: {exc.strerror or exc}") from None
        if entries and not is_report_dir(out):
            shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
            raise refuse(f"is not empty ({shown}) and is not an earlier report (no report.json "
                         "written by cno-analysis report); the report replaces its output "
                         "directory whole, so give an empty or new directory")
    return out
