"""Writing a run to disk (CONTRACT.md s. 3): every file whole or not at all.

Each file is written under a temporary name in the output directory and renamed over the final
name (an atomic rename on POSIX), so a reader never sees a partial file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["write_outputs"]


def _atomic(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_outputs(result, out_dir, *, animate: bool = False) -> list[Path]:
    """Write trajectory.npz, summary.json, trajectories.png, spacing.png (and a GIF).

    Parameters
    ----------
    result : SimulationResult
    out_dir : path
        Created if missing.
    animate : bool
        Also write ``trajectories.gif``.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InputError
        ``out_dir`` exists and is not a directory, or cannot be created or written.
    """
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
            _atomic(out / name, lambda fh, fig=fig: fig.savefig(fh, format="png", dpi=120))
            sim_figures.close(fig)
            written.append(out / name)
        if animate:
            path = out / "trajectories.gif"
            tmp = out / f".{path.name}.tmp.gif"
            try:
                sim_figures.save_animation(result, tmp)
                os.replace(tmp, path)
            finally:
                if tmp.exists():
                    tmp.unlink()
            written.append(path)
    except PermissionError as exc:
        raise InputError(f"{out}: cannot write: {exc}") from None
    return written
