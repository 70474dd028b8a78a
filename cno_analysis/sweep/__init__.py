"""``cno-analysis sweep``: ``check`` over a parameter grid or quasi-random samples, on Dask.

Public index (docs/interface.md s. 8); the work lives in the modules:

- :mod:`.spec`: the SPEC file, validated with field-named errors;
- :mod:`.points`: grid and Sobol / Latin-hypercube points, and their resume keys;
- :mod:`.task`: one point = ``check``'s own providers on one parameter set = one row;
- :mod:`.store`: results.parquet and the journal of finished rows;
- :mod:`.runner`: the Dask driver (embedded LocalCluster or a scheduler address);
- :mod:`.figures`: phase diagrams from results.parquet alone.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

from ..progress import Progress
from .points import Point, code_version, generate_points
from .spec import ANALYSES, DEFAULT_ANALYSES, SweepSpec, load, loads

__all__ = ["ANALYSES", "DEFAULT_ANALYSES", "SweepSpec", "load", "loads", "Point",
           "generate_points", "code_version", "run_sweep"]


if TYPE_CHECKING:
    from .runner import SweepResult


def run_sweep(spec: SweepSpec, out_dir: str | os.PathLike, *, scheduler: str | None = None,
              workers: int | None = None, resume: bool = False,
              progress: Progress | None = None, figures: bool = True,
              client: Any = None) -> SweepResult:
    """Run every point of ``spec`` not yet stored; write results.parquet, summary.json and the
    figures to ``out_dir`` (imported lazily: it loads Dask).

    Parameters
    ----------
    spec : SweepSpec
        From :func:`load` / :func:`loads`.
    out_dir : str or path
        Created if needed; refused if it holds an earlier sweep and ``resume`` is false.
    scheduler : str, optional
        A running Dask scheduler (``tcp://host:port``); default an embedded LocalCluster.
    workers : int, optional
        LocalCluster processes, or the workers to wait for at a scheduler.
    resume : bool
        Keep the stored rows of this sweep's points and code version; run only the others.
    progress : callable, optional
        Receives the counter line (points done, rate, ETA) as
        :class:`cno_analysis.progress.Update` messages; ``None`` (default) is silent.
    figures : bool
        Draw the phase diagrams.
    client : dask.distributed.Client, optional
        Use this client instead of starting one.

    Returns
    -------
    SweepResult
        ``summary`` (the summary.json dict), ``figures``, ``complete``.

    Raises
    ------
    InputError
        Unusable output directory, scheduler or workers (before any point runs).
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    Not run here: a cluster takes seconds to start (``tests/test_sweep_run.py`` runs sweeps).

    >>> spec = loads('[axes]\\n"potential.c_r" = { values = [0.5, 2.0] }\\n')
    >>> r = run_sweep(spec, "/tmp/cno-sweep", workers=1)          # doctest: +SKIP
    >>> r.summary["done"], r.summary["points"]                    # doctest: +SKIP
    (2, 2)

    See :func:`cno_analysis.sweep.runner.run_sweep`.
    """
    from .runner import run_sweep as _run

    return _run(spec, out_dir, scheduler=scheduler, workers=workers, resume=resume,
                progress=progress, figures=figures, client=client)
