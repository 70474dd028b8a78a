"""Atomic file writes that keep the user's umask: the one way every product writes a file.

A file is written under a temporary name in its own directory, given the mode a plain
``open`` would give it (0666 less the umask; ``mkstemp`` alone makes it 0600), and renamed over
the target: a reader sees the old file or the new one, never a half-written one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["current_umask", "atomic_path", "write_atomic"]


def current_umask() -> int:
    """The process's umask, read without changing it where the OS allows."""
    try:  # /proc avoids os.umask's set-and-restore, which races with other threads
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike, *, prefix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success it is renamed over ``target``.

    For writers that want a file name (``savefig``, ``pyarrow.parquet.write_table``). On any
    exception, Ctrl-C included, the temporary is removed and ``target`` is left as it was.

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> with atomic_path(d / "x.txt") as tmp:
    ...     _ = tmp.write_text("hello")
    >>> (d / "x.txt").read_text(), sorted(p.name for p in d.iterdir())
    ('hello', ['x.txt'])
    """
    target = Path(target)
    directory = target.parent
    fd, tmp = tempfile.mkstemp(prefix=prefix or f".{target.name}.", suffix=".tmp",
                               dir=directory)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_atomic(target: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``target`` atomically, with the umask's mode.

    Examples
    --------
    >>> import tempfile, stat
    >>> p = write_atomic(Path(tempfile.mkdtemp()) / "a.json", "{}\\n")
    >>> p.read_text(), oct(stat.S_IMODE(p.stat().st_mode)) == oct(0o666 & ~current_umask())
    ('{}\\n', True)
    """
    target = Path(target)
    with atomic_path(target) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data, encoding="utf-8")
    return target
