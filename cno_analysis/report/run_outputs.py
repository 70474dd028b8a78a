"""Writing a run to disk (docs/interface.md s. 3): the folder holds one run's complete set, or the
previous one unchanged.

The whole set (trajectory.npz, the figures, the GIF with ``animate``, summary.json last) is
written into a temporary sibling directory ``.<DIR>.cno-sim-<random>.tmp`` and swapped in with
one atomic ``renameat2(RENAME_EXCHANGE)`` (Linux; elsewhere two renames, with the earlier
directory put back if the second fails); the earlier set is then deleted. A run that fails, is
interrupted or killed before the swap leaves DIR as it was. An exclusive lock on DIR
(:class:`cno_analysis.outdir.OutputLock`) refuses a second concurrent writer, and the
temporaries of killed writers are removed under it.

A directory that holds other files than a run's set (the user's notes, a parameter file), or
that is the current directory or one of its ancestors, is not swapped (that would move the
user's files, or the shell's working directory, away): the set is written into a temporary
subdirectory ``DIR/.cno-sim-<random>.tmp`` and its files renamed into DIR one by one,
summary.json last, each rename atomic; only a crash inside that commit (microseconds) could
leave a mix. Other files are never touched.
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..jsonio import dumps
from ..outdir import SIM_TMP_TAG, OutputLock, check_output_dir, exchange_directories
from ..simulate.result import SimulationResult, add_output_time

__all__ = ["write_outputs", "GIF_NAME", "OUTPUT_NAMES"]

#: The animation, written only with ``animate=True``.
GIF_NAME = "trajectories.gif"

#: Every file a run may write; a directory holding only these (or nothing) is swapped whole.
OUTPUT_NAMES = ("trajectory.npz", "trajectories.png", "spacing.png", GIF_NAME, "summary.json")


def _write_set(result, dest: Path, animate: bool, t0: float) -> list[str]:
    """Write the run's files into ``dest`` (a fresh directory); summary.json last, with the
    time spent writing charged to ``output_time_s`` / ``wall_time_s``. Returns the names."""
    from . import sim_figures

    names = []
    with open(dest / "trajectory.npz", "wb") as fh:
        np.savez_compressed(fh, t=result.t, state=result.state, desired=result.desired,
                            reference=result.reference)
    names.append("trajectory.npz")
    for name, make in (("trajectories.png", sim_figures.trajectories),
                       ("spacing.png", sim_figures.spacing)):
        fig = make(result)
        try:
            with open(dest / name, "wb") as fh:
                fig.savefig(fh, format="png", dpi=120)
        finally:
            sim_figures.close(fig)
        names.append(name)
    if animate:
        sim_figures.save_animation(result, dest / GIF_NAME)  # the writer wants a .gif name
        names.append(GIF_NAME)
    add_output_time(result.summary, time.perf_counter() - t0)
    (dest / "summary.json").write_text(dumps(result.summary) + "\n", encoding="utf-8")
    names.append("summary.json")
    return names


def _swappable(out: Path) -> bool:
    """DIR holds nothing but a run's files, is not (an ancestor of) the current directory and
    its parent can take a sibling."""
    try:
        entries = [e.name for e in out.iterdir()]
        cwd = Path.cwd().resolve()
    except OSError:
        return False
    if cwd == out or out in cwd.parents:
        return False
    if not os.access(out.parent, os.W_OK | os.X_OK):
        return False
    return all(name in OUTPUT_NAMES for name in entries)


def _discard_tree(path: Path | None) -> None:
    if path is not None:
        shutil.rmtree(path, ignore_errors=True)


def _swap_in(result, out: Path, animate: bool, t0: float) -> list[str]:
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}{SIM_TMP_TAG}", suffix=".tmp",
                                dir=out.parent))
    old = None
    try:
        names = _write_set(result, tmp, animate, t0)
        # mkdtemp makes it 0700; give it the mode of the directory it replaces
        os.chmod(tmp, stat.S_IMODE(out.stat().st_mode))
        if exchange_directories(tmp, out):
            old, tmp = tmp, None  # the previous set, now under the temporary name
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}{SIM_TMP_TAG}", suffix=".old",
                                        dir=out.parent))
            os.rmdir(old)
            os.rename(out, old)
            try:
                os.rename(tmp, out)
                tmp = None
            except BaseException:
                keep, old = old, None
                try:
                    os.rename(keep, out)  # put the earlier set back
                except OSError:
                    pass
                raise
        return names
    finally:
        _discard_tree(tmp)  # a failed or interrupted write leaves no temporary behind
        _discard_tree(old)


def _commit_in_place(result, out: Path, animate: bool, t0: float) -> list[str]:
    stage = Path(tempfile.mkdtemp(prefix=SIM_TMP_TAG, suffix=".tmp", dir=out))
    try:
        names = _write_set(result, stage, animate, t0)
        mode = 0o666 & ~_umask()
        for name in names:  # summary.json last
            os.chmod(stage / name, mode)
            os.replace(stage / name, out / name)
        if not animate:
            # a GIF of an earlier run would pass for this run's animation
            try:
                os.unlink(out / GIF_NAME)
            except FileNotFoundError:
                pass
        return names
    finally:
        _discard_tree(stage)


def _umask() -> int:
    from ..outdir import current_umask
    return current_umask()


def write_outputs(result: SimulationResult, out_dir: str | os.PathLike, *,
                  animate: bool = False, lock: OutputLock | None = None) -> list[Path]:
    """Write trajectory.npz, summary.json, trajectories.png, spacing.png (and a GIF) as one set.

    Parameters
    ----------
    result : SimulationResult
        Its ``summary`` gets the time of this write added to ``output_time_s`` and
        ``wall_time_s`` (also in the summary.json written).
    out_dir : path
        Created if missing. Holding only an earlier run's files, it is replaced whole and
        atomically; holding other files too, those are kept and the run's files are replaced
        one by one (see the module docstring). An earlier ``trajectories.gif`` does not survive
        a run without ``animate``.
    animate : bool
        Also write ``trajectories.gif``.
    lock : OutputLock, optional
        The lock on ``out_dir`` when the caller holds it already (the CLI takes it before the
        run, so that a concurrent run is refused before any work); else it is taken here.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InputError
        ``out_dir`` is empty, exists and is not a directory, cannot be created or written, or
        another run is writing into it.
    OSError
        The disk is full or a file-size limit was hit (``ENOSPC``, ``EFBIG``, ...): nothing of
        this run is left in ``out_dir``.

    Examples
    --------
    >>> import tempfile
    >>> from cno_analysis.params import DEFAULT
    >>> from cno_analysis.simulate import simulate
    >>> from cno_analysis.report import write_outputs
    >>> out = Path(tempfile.mkdtemp()) / "run"
    >>> files = write_outputs(simulate(DEFAULT.replace(scenario={"duration": 0.05})), out)
    >>> sorted(p.name for p in files)
    ['spacing.png', 'summary.json', 'trajectories.png', 'trajectory.npz']
    """
    t0 = time.perf_counter()
    check_output_dir(out_dir, kind="simulate", option="out_dir")
    own = lock is None
    if own:
        lock = OutputLock(out_dir, option="out_dir")
    try:
        lock.remove_stale_temporaries()
        out = lock.path
        try:
            if _swappable(out):
                names = _swap_in(result, out, animate, t0)
            else:
                names = _commit_in_place(result, out, animate, t0)
        except PermissionError as exc:
            raise InputError(f"{out}: cannot write: {exc}") from None
        lock.created = False  # it holds a run now: keep it
    finally:
        if own:
            lock.release()
    return [out / name for name in names]
