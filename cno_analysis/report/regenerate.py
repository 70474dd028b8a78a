"""Regenerate every committed report under ``reports/`` (one command, never hand-edited)::

    python -m cno_analysis.report.regenerate            # all of them
    python -m cno_analysis.report.regenerate fig5_flocking   # just one

Each entry of :data:`REPORTS` names a parameter file (the paper's scenario files under
``examples/`` and our own set under ``reports/sources/``) and writes ``reports/<name>/``; the
index ``reports/README.md`` is rewritten from the reports' ``report.json`` files.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from .. import params as params_mod
from ..progress import Progress, checked, to_stderr
from .write import build_report

__all__ = ["ROOT", "REPORTS", "regenerate", "write_index", "render_index", "main"]

ROOT = Path(__file__).resolve().parents[2]

#: name -> parameter file (relative to the repository root).
REPORTS: dict[str, str] = {
    "fig4_path": "examples/fig4_path.toml",
    "fig5_flocking": "examples/fig5_flocking.toml",
    "fig6_tunnel": "examples/fig6_tunnel.toml",
    "h_stable": "reports/sources/h_stable.toml",
}


def write_index(out_root: Path | None = None) -> Path:
    """Write ``reports/README.md`` (:func:`render_index`)."""
    out_root = out_root or ROOT / "reports"
    index = out_root / "README.md"
    index.write_text(render_index(out_root), encoding="utf-8")
    return index


def render_index(out_root: Path | None = None) -> str:
    """The index of the reports: each one's source and verdict, the checks that do not pass
    (read from its ``report.json``), and the command that regenerates them."""
    import json

    out_root = out_root or ROOT / "reports"
    lines = ["# Generated reports", "",
             "Regenerated, never edited, by one command (from the repository root):", "",
             "    python -m cno_analysis.report.regenerate", "",
             "Each directory holds `report.html` (self-contained), `report.md`, `report.json` and "
             "`figures/`, as written by `cno-analysis report FILE --out reports/NAME`.", "",
             "| report | parameter file | verdict | checks not passing |", "|---|---|---|---|"]
    for name, src in REPORTS.items():
        path = out_root / name / "report.json"
        if not path.exists():
            lines.append(f"| {name} | `{src}` | not generated | |")
            continue
        d = json.loads(path.read_text(encoding="utf-8"))
        bad = ", ".join(f"`{c['name']}` ({c['status']})" for c in d["checks"]
                        if c["status"] != "pass") or "none"
        lines.append(f"| [{name}]({name}/report.md) | `{src}` | {d['verdict']} | {bad} |")
    lines += ["", "`h_stable` is our own set (`reports/sources/h_stable.toml`, chosen to be H-stable "
              "with r* well inside s_d and far above the robots' size; its comments say why).",
              ""]
    return "\n".join(lines)


def regenerate(names: Sequence[str] | None = None, *, out_root: Path | None = None,
               progress: Progress | None = None) -> dict:
    """Rebuild the reports ``names`` (default: all of :data:`REPORTS`).

    Parameters
    ----------
    names : sequence of str, optional
        Keys of :data:`REPORTS`.
    out_root : Path, optional
        Default the repository's ``reports/``.
    progress : callable, optional
        Passed to :func:`~cno_analysis.report.write.build_report`; ``None`` is silent.

    Returns
    -------
    dict
        name -> :class:`~cno_analysis.report.assemble.Report`, or the reason it was skipped
        (its parameter file does not exist yet).

    Raises
    ------
    KeyError
        A name that is not in :data:`REPORTS`.
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    Not run here: each report takes about 15 s.

    >>> regenerate(["h_stable"], out_root=Path("/tmp/reports"))      # doctest: +SKIP
    {'h_stable': Report(...)}
    """
    progress = checked(progress)
    out_root = out_root or ROOT / "reports"
    done = {}
    for name in names or REPORTS:
        if name not in REPORTS:
            raise KeyError(f"unknown report {name!r}; known: {', '.join(REPORTS)}")
        src = ROOT / REPORTS[name]
        if not src.exists():
            done[name] = f"skipped: {REPORTS[name]} does not exist"
            continue
        params = params_mod.load(src)
        done[name] = build_report(params, out_root / name, progress=progress,
                                  source=REPORTS[name])
    write_index(out_root)
    return done


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    for name, rep in regenerate(argv or None, progress=to_stderr()).items():
        if isinstance(rep, str):
            print(f"{name}: {rep}")
        else:
            print(f"{name}: verdict {rep.check.verdict}, {len(rep.figures)} figures, "
                  f"{rep.wall_time_s:.1f} s -> reports/{name}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
