"""Regenerate every committed report under ``reports/`` (one command, never hand-edited)::

    python -m cno_analysis.report.regenerate            # all of them
    python -m cno_analysis.report.regenerate fig5_flocking   # just one

Each entry of :data:`REPORTS` names a parameter file (the paper's scenario files under
``examples/`` and our own set under ``reports/sources/``) and writes ``reports/<name>/``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .. import params as params_mod
from .build import build_report

__all__ = ["ROOT", "REPORTS", "regenerate", "main"]

ROOT = Path(__file__).resolve().parents[2]

#: name -> parameter file (relative to the repository root).
REPORTS: dict[str, str] = {
    "fig4_path": "examples/fig4_path.toml",
    "fig5_flocking": "examples/fig5_flocking.toml",
    "fig6_tunnel": "examples/fig6_tunnel.toml",
    "h_stable": "reports/sources/h_stable.toml",
}


def regenerate(names=None, *, out_root: Path | None = None, progress=None) -> dict:
    """Rebuild the reports ``names`` (default: all of :data:`REPORTS`).

    Returns
    -------
    dict
        name -> :class:`~cno_analysis.report.build.Report`, or the reason it was skipped
        (its parameter file does not exist yet).
    """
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
    return done


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    show = (lambda line: print(line, file=sys.stderr, flush=True)) if sys.stderr.isatty() else None
    for name, rep in regenerate(argv or None, progress=show).items():
        if isinstance(rep, str):
            print(f"{name}: {rep}")
        else:
            print(f"{name}: verdict {rep.check.verdict}, {len(rep.figures)} figures, "
                  f"{rep.wall_time_s:.1f} s -> reports/{name}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
