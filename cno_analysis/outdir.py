"""Output directories (``--out``): checked before any work, locked while written.

``report`` replaces its output directory whole, so it must refuse any directory that holds
something other than an earlier report; ``simulate`` swaps in its whole set when the directory
holds only an earlier run, and otherwise replaces its own files and keeps the others, so any
writable directory will do (:mod:`cno_analysis.simulate.outputs`). Both commands call
:func:`check_output_dir` before computing anything, so a bad ``--out`` fails at once, not after
the whole run. :class:`OutputLock` keeps a second writer out of a directory being written, and
:func:`exchange_directories` swaps two directories atomically.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .errors import InputError
from .fileio import current_umask   # re-exported: report's writers import it from here

__all__ = ["check_output_dir", "is_report_dir", "current_umask", "REPORT_FILES_SCHEMA",
           "OutputLock", "exchange_directories", "SIM_TMP_TAG"]

#: ``schema`` of the ``report.json`` that marks a directory as written by ``report``.
REPORT_FILES_SCHEMA = "cno-analysis/check/1"

_KINDS = ("report", "simulate")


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
        of ``inputs``. ``"simulate"`` keeps files that are not its own: any writable directory
        will do.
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


# --------------------------------------------------------------------------- writer's lock

#: Prefix of every temporary that ``simulate`` leaves next to or inside its output directory
#: while it writes; anything with it found under the lock is stale (a killed run's).
SIM_TMP_TAG = ".cno-sim-"

#: Temporaries of earlier versions (one file at a time: ``.<name>.<random>.tmp`` and
#: ``.trajectories.gif.<random>.tmp.gif``), removed too.
LEGACY_TMP_NAMES = ("trajectory.npz", "summary.json", "trajectories.png", "spacing.png",
                    "trajectories.gif")


class OutputLock:
    """An exclusive ``flock`` on an output directory, held while one run writes into it.

    The directory is created if missing (and removed again by :meth:`release` when it was
    created here and is still empty, so a failed first run leaves nothing behind). A second
    writer, in this process or another, is refused at once with :class:`InputError`; the lock
    dies with its process (SIGKILL included), so it is never stale.
    """

    def __init__(self, path, *, kind: str = "simulate", option: str = "--out"):
        import fcntl

        self.path = Path(os.fspath(path)).resolve()
        self.option = option
        self.kind = kind
        self.fd = None
        self.created = False
        for _ in range(5):
            try:
                self.path.mkdir(parents=True)
                self.created = True
            except FileExistsError:
                pass
            except OSError as exc:
                raise InputError(f"{option} {os.fspath(path)!r}: cannot create the output "
                                 f"directory: {exc.strerror or exc}") from None
            try:
                fd = os.open(self.path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
            except FileNotFoundError:
                continue  # swapped away between mkdir and open: try again
            except OSError as exc:
                raise InputError(f"{option} {os.fspath(path)!r}: cannot open the output "
                                 f"directory: {exc.strerror or exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise InputError(
                    f"{option} {os.fspath(path)!r}: another cno-analysis {kind} is writing into "
                    "this directory right now; wait for it to finish or give another --out") \
                    from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self.fd = fd
                return
            os.close(fd)  # the directory was swapped while we locked the old one: again
        raise InputError(f"{option} {os.fspath(path)!r}: the directory keeps being replaced by "
                         "another writer")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
        return False

    @property
    def held(self) -> bool:
        return self.fd is not None

    def release(self) -> None:
        """Unlock (idempotent); remove the directory if this lock created it and it is empty."""
        if self.fd is None:
            return
        fd, self.fd = self.fd, None
        if self.created:
            try:
                os.rmdir(self.path)  # only succeeds while empty
            except OSError:
                pass
        os.close(fd)

    def remove_stale_temporaries(self) -> list[Path]:
        """Delete what killed writers of this directory left: ``.<name>.cno-sim-*`` beside it,
        ``.cno-sim-*`` and the older per-file temporaries inside it. Safe only under the lock
        (no live writer of this directory exists). Returns what was removed."""
        import shutil

        removed = []
        candidates = []
        try:
            candidates += [p for p in self.path.parent.iterdir()
                           if p.name.startswith(f".{self.path.name}{SIM_TMP_TAG}")]
        except OSError:
            pass
        try:
            for p in self.path.iterdir():
                legacy = any(p.name.startswith(f".{n}.") and
                             (p.name.endswith(".tmp") or p.name.endswith(".tmp.gif"))
                             for n in LEGACY_TMP_NAMES)
                if p.name.startswith(SIM_TMP_TAG) or legacy:
                    candidates.append(p)
        except OSError:
            pass
        for p in candidates:
            try:
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                else:
                    p.unlink()
                removed.append(p)
            except OSError:
                pass
        return removed


def exchange_directories(a, b) -> bool:
    """Atomically swap two directories (Linux ``renameat2(RENAME_EXCHANGE)``): afterwards the
    path ``a`` holds what ``b`` held and vice versa, with no moment where either is missing.
    Returns False when the system cannot (then nothing changed)."""
    import ctypes
    import ctypes.util
    import errno

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    renameat2.restype = ctypes.c_int
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    if renameat2(AT_FDCWD, os.fsencode(os.fspath(a)), AT_FDCWD, os.fsencode(os.fspath(b)),
                 RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP if hasattr(errno, "ENOTSUP") else -1):
        return False
    raise OSError(err, os.strerror(err), os.fspath(a))
