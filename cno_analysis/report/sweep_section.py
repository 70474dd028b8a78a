"""The ``sweep`` section of a report: a ``cno-analysis sweep`` output embedded (issue 14).

``cno-analysis report [FILE] --sweep DIR`` adds the sweep's phase diagrams, redrawn from
``DIR/results.parquet`` alone (:func:`cno_analysis.sweep.figures.phase_figures`, as
``python -m cno_analysis.sweep.figures`` does), and its counts, taken from the stored rows
themselves (``summary.json`` is shown beside them, not trusted for them). :func:`check_sweep_dir`
refuses an unusable DIR before any work.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

from ..errors import InputError
from ..status import FAIL, INCONCLUSIVE, PASS

__all__ = ["check_sweep_dir", "sweep_data", "sweep_section"]


def check_sweep_dir(path, option: str = "--sweep") -> Path:
    """``path`` as a sweep output directory, or :class:`InputError` naming ``option``.

    It must be a directory holding a readable ``results.parquet`` written by
    ``cno-analysis sweep`` (its schema metadata ``cno-analysis.sweep`` present).
    """
    from ..sweep import store

    p = Path(os.fspath(path))
    shown = f"{option} {os.fspath(path)!r}"
    if not p.exists():
        raise InputError(f"{shown}: no such directory (give the --out DIR of a sweep)")
    if not p.is_dir():
        raise InputError(f"{shown}: is not a directory (give the --out DIR of a sweep)")
    results = p / store.RESULTS
    if not results.is_file():
        raise InputError(f"{shown}: holds no {store.RESULTS} (run `cno-analysis sweep SPEC "
                         f"--out {os.fspath(path)}` first)")
    try:
        meta = store.read_metadata(results)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a bad file
        raise InputError(f"{shown}: {store.RESULTS} is not a readable Parquet file "
                         f"({type(exc).__name__}: {exc})") from None
    if not meta.get("schema", "").startswith("cno-analysis/sweep/"):
        raise InputError(f"{shown}: {store.RESULTS} was not written by cno-analysis sweep "
                         "(no cno-analysis.sweep schema metadata)")
    return p


def sweep_data(sweep_dir) -> dict:
    """The numbers the section shows: counts from the stored rows, plus summary.json."""
    from ..sweep import store

    d = Path(sweep_dir)
    rows = store.read_rows_file(d / store.RESULTS)
    meta = store.read_metadata(d / store.RESULTS)
    verdicts = Counter(r.get("verdict") for r in rows)
    h = Counter(r.get("scalability.h_stable") for r in rows if "scalability.h_stable" in r)
    summary = None
    if (d / store.SUMMARY).is_file():
        try:
            summary = json.loads((d / store.SUMMARY).read_text(encoding="utf-8"))
        except ValueError:
            summary = None
    return {
        "dir": os.fspath(sweep_dir),
        "points": len(rows),
        "verdicts": {v: verdicts.get(v, 0) for v in (PASS, FAIL, INCONCLUSIVE)},
        "h_stable": ({"true": h.get(True, 0), "false": h.get(False, 0),
                      "null": h.get(None, 0)} if h else None),
        "errors": sum(1 for r in rows if r.get("error")),
        "axes": list(meta.get("axes", [])),
        "analyses": list(meta.get("analyses", [])),
        "design": meta.get("design"),
        "code_version": meta.get("code_version"),
        "summary": summary,
    }


def sweep_section(ctx, sweep_dir):
    """The report section of the sweep in ``sweep_dir`` (checked by :func:`check_sweep_dir`)."""
    from ..sweep import store
    from ..sweep.figures import phase_figures
    from .section import Section

    s = Section("sweep", "Parameter sweep (cno-analysis sweep)")
    ctx.say("drawing the sweep's phase diagrams")
    data = sweep_data(sweep_dir)
    s.data = data
    v = data["verdicts"]
    planned = (data["summary"] or {}).get("points")
    s.text.append(
        f"{data['points']} points of {data['dir']}/{store.RESULTS} over "
        f"{', '.join(data['axes']) or 'no axis'} ({data['design']}), analyses "
        f"{', '.join(data['analyses'])}: each row is check's own providers on that parameter "
        "set. The figures are redrawn from the Parquet file alone.")
    s.table = [("points stored", str(data["points"])
                + (f" of {planned}" if planned is not None else "")),
               ("pass / fail / inconclusive", f"{v[PASS]} / {v[FAIL]} / {v[INCONCLUSIVE]}"),
               ("rows with an error", str(data["errors"]))]
    if data["h_stable"] is not None:
        h = data["h_stable"]
        s.table.append(("H-stable / catastrophic / not computed",
                        f"{h['true']} / {h['false']} / {h['null']}"))
    if data["summary"] is not None:
        sm = data["summary"]
        rate = sm.get("points_per_s")
        s.table.append(("run", f"{sm.get('workers')} worker(s) on {sm.get('scheduler')}, "
                               f"{sm.get('wall_time_s', 0):.1f} s"
                        + (f", {rate:.1f} points/s" if isinstance(rate, (int, float)) else "")))
    s.table.append(("code version", str(data["code_version"])))
    for name, fig in phase_figures(Path(sweep_dir) / store.RESULTS).items():
        stem = name[:-4] if name.endswith(".png") else name
        s.figures.append(ctx.figure(f"sweep_{stem}", fig,
                                    f"Sweep: {stem.replace('_', ' ')} (from {data['dir']})"))
    return s
