"""Writing a report: :func:`write_report` puts a gathered :class:`~.assemble.Report` on disk as
``report.html`` (self-contained, figures embedded), ``report.md``, ``report.json`` (the check
object plus a ``report`` key holding everything the report shows) and ``figures/*.png``,
atomically: into a temporary directory next to ``out_dir``, then renamed over it.
:func:`build_report` gathers and writes (``cno-analysis report``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from ..errors import InputError
from ..jsonio import dumps
from ..params import Params
from ..progress import Progress
from .assemble import Report, gather

__all__ = ["write_report", "build_report"]


def write_report(report: Report, out_dir: str | os.PathLike) -> Path:
    """Write ``report`` to ``out_dir`` atomically (temporary directory, then rename).

    ``out_dir`` is replaced whole, so it must be new, empty or an earlier report
    (:func:`cno_analysis.outdir.check_output_dir`, checked again here because the directory may
    have changed while the report was gathered).

    Parameters
    ----------
    report : Report
        From :func:`gather`.
    out_dir : str or path
        The report's directory.

    Returns
    -------
    Path
        ``out_dir``, holding report.html, report.md, report.json and figures/.

    Raises
    ------
    InputError
        ``out_dir`` is refused by ``check_output_dir`` or cannot be written.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> out = write_report(gather(DEFAULT), "/tmp/cno-report")   # doctest: +SKIP
    >>> sorted(p.name for p in out.iterdir())                   # doctest: +SKIP
    ['figures', 'report.html', 'report.json', 'report.md']
    """
    from ..outdir import check_output_dir, current_umask
    from . import html, markdown

    out = check_output_dir(out_dir, kind="report", option="out_dir",
                           inputs=[report.source] if report.source else [])
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise InputError(f"{out}: cannot write the report: {exc}") from None
    old = None
    try:
        (tmp / "figures").mkdir()
        for name, png in report.figures.items():
            (tmp / "figures" / f"{name}.png").write_bytes(png)
        (tmp / "report.json").write_text(
            dumps(report.to_dict(), indent=1) + "\n", encoding="utf-8")
        (tmp / "report.md").write_text(markdown.render(report), encoding="utf-8")
        (tmp / "report.html").write_text(html.render(report), encoding="utf-8")
        # mkdtemp makes it 0700; give it the mode a plain mkdir would
        os.chmod(tmp, 0o777 & ~current_umask())
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=parent))
            os.rmdir(old)
            os.rename(out, old)
        try:
            os.rename(tmp, out)
            tmp = None
        except BaseException:
            if old is not None:
                # put the earlier report back; if even that fails, keep it under its
                # temporary name rather than delete it
                keep, old = old, None
                try:
                    os.rename(keep, out)
                except OSError:
                    pass
            raise
    except PermissionError as exc:
        raise InputError(f"{out}: cannot write the report: {exc}") from None
    finally:
        if tmp is not None:  # a failed or interrupted write leaves no temporary behind
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    return out


def build_report(params: Params, out_dir: str | os.PathLike, *,
                 progress: Progress | None = None, source: str | None = None,
                 paper_scenarios: bool = True,
                 sweep: str | os.PathLike | None = None) -> Report:
    """Gather the report of ``params`` and write it to ``out_dir`` (docs/interface.md s. 4).

    Parameters
    ----------
    params : Params
    out_dir : path
        Replaced whole (atomically) by the new report.
    progress : callable, optional
        As in :func:`gather` (the CLI passes one only when stderr is a terminal).
    source : str, optional
        The parameter file's path, shown in the report.
    paper_scenarios : bool
        Also run the paper's Fig. 4-6 scenarios (``examples/``) with these gains.
    sweep : path, optional
        Output directory of ``cno-analysis sweep`` to embed (its phase diagrams and counts, the
        ``sweep`` section).

    Returns
    -------
    Report
        What was written (:func:`gather`).

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.
    InputError
        ``out_dir`` is refused (:func:`write_report`); checked only after the analyses, so a
        caller should check it first (the CLI does).
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    Not run here: a whole report takes about 15 s (``tests/test_report.py`` builds them).

    >>> from cno_analysis.params import DEFAULT
    >>> r = build_report(DEFAULT, "/tmp/cno-report")           # doctest: +SKIP
    >>> sorted(p.name for p in Path("/tmp/cno-report").iterdir())  # doctest: +SKIP
    ['figures', 'report.html', 'report.json', 'report.md']
    """
    report = gather(params, source=source, progress=progress, paper_scenarios=paper_scenarios,
                    sweep=sweep)
    write_report(report, out_dir)
    return report
