"""Writing a run to disk (CONTRACT.md s. 3): every file whole or not at all.

Each file is written under a unique temporary name in the output directory and renamed over the
final name (an atomic rename on POSIX), so a reader never sees a partial file and two runs
writing into one directory never touch each other's temporaries.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..outdir import check_output_dir, current_umask

__all__ = ["write_outputs", "GIF_NAME"]

#: The animation, written only with ``animate=True``.
GIF_NAME = "trajectories.gif"


def _file_mode() -> int:
    # mkstemp creates 0600 files; give outputs the mode a plain open() would
    return 0o666 & ~current_umask()


def _temp_path(path: Path, suffix: str = ".tmp") -> Path:
    """A new, unique, empty file next to ``path`` (``.<name>.<random><suffix>``)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    return Path(tmp)


def _discard(tmp: Path) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def _atomic(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    done = False
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            os.fchmod(fh.fileno(), _file_mode())
        os.replace(tmp, path)
        done = True
    finally:
        if not done:  # a failed or interrupted write leaves no partial file behind
            _discard(Path(tmp))


def _atomic_gif(path: Path, result) -> None:
    from ..report import sim_figures

    # the writer picks the format from the extension, hence the .gif suffix
    tmp = _temp_path(path, suffix=".tmp.gif")
    done = False
    try:
        sim_figures.save_animation(result, tmp)
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
        done = True
    finally:
        if not done:
            _discard(tmp)


def write_outputs(result, out_dir, *, animate: bool = False) -> list[Path]:
    """Write trajectory.npz, summary.json, trajectories.png, spacing.png (and a GIF).

    Parameters
    ----------
    result : SimulationResult
    out_dir : path
        Created if missing; other files in it are kept, except a ``trajectories.gif`` of an
        earlier run when ``animate`` is false.
    animate : bool
        Also write ``trajectories.gif``.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InputError
        ``out_dir`` is empty, exists and is not a directory, or cannot be created or written.
    """
    check_output_dir(out_dir, kind="simulate", option="out_dir")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"{out}: exists and is not a directory") from None
    except OSError as exc:
        raise InputError(f"{out}: cannot create the output directory: {exc}") from None
    from ..report import sim_figures

    written: list[Path] = []
    try:
        if not animate:
            # a GIF of an earlier run would pass for this run's animation
            _discard(out / GIF_NAME)

        def npz(fh):
            np.savez_compressed(fh, t=result.t, state=result.state, desired=result.desired,
                                reference=result.reference)
        _atomic(out / "trajectory.npz", npz)
        written.append(out / "trajectory.npz")

        def summary(fh):
            fh.write((json.dumps(result.summary, indent=2, allow_nan=False) + "\n").encode())
        _atomic(out / "summary.json", summary)
        written.append(out / "summary.json")

        for name, make in (("trajectories.png", sim_figures.trajectories),
                           ("spacing.png", sim_figures.spacing)):
            fig = make(result)
            try:
                _atomic(out / name, lambda fh, fig=fig: fig.savefig(fh, format="png", dpi=120))
            finally:
                sim_figures.close(fig)
            written.append(out / name)
        if animate:
            _atomic_gif(out / GIF_NAME, result)
            written.append(out / GIF_NAME)
    except PermissionError as exc:
        raise InputError(f"{out}: cannot write: {exc}") from None
    return written
