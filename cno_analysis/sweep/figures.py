"""Phase diagrams of a sweep, drawn from ``results.parquet`` alone.

``python -m cno_analysis.sweep.figures DIR`` (or a path to results.parquet) regenerates
``DIR/figures/*.png`` from the Parquet file: its rows carry every parameter and its schema
metadata names the axes. Figures, for each pair of axes (at most :data:`MAX_PAIRS`), one panel
per value of the other axes when there are few (:data:`MAX_PANELS`):

- ``verdict_X_Y.png``: the verdict of every point;
- ``h_stability_X_Y.png``: ``scalability.h_stable`` with the analytic H-stability boundary of
  the untruncated potential (``cno_analysis.formation.scalability``): stable iff
  c_r min(l_r, l_a) >= c_a l_a, i.e. c_r l_r >= c_a l_a when l_r < l_a and c_r >= c_a when
  l_r > l_a, drawn as the line where the two sides are equal, whenever X and Y are among
  c_r, l_r, c_a, l_a;
- ``spacing_X_Y.png``: ``formation.min_spacing`` (the N-robot equilibrium) or else
  ``pair.spacing`` (r*) as a colour map;
- ``tracking_d_k_gamma.png``: ``tracking.d / (W / gamma)`` over (k, gamma), W =
  ``reference.max_speed``: how far the certified bound of (eq. 5) is above the bound that
  holds when no target passes through the robot.
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np

from ..fileio import atomic_path
from . import store as store_mod

__all__ = ["MAX_PAIRS", "MAX_PANELS", "h_stability_margin", "phase_figures", "write_figures",
           "main"]

MAX_PAIRS = 6
MAX_PANELS = 6
_POTENTIAL = ("potential.c_r", "potential.l_r", "potential.c_a", "potential.l_a")
_VERDICT_COLOURS = {"pass": "#2ca02c", "fail": "#d62728", "inconclusive": "#7f7f7f"}
#: A worse verdict hides a better one where points overlap (fail over inconclusive over pass).
_VERDICT_RANK = {"pass": 0, "inconclusive": 1, "fail": 2}


def h_stability_margin(c_r, l_r, c_a, l_a):
    """log(c_r min(l_r, l_a) / (c_a l_a)): >= 0 exactly where the untruncated potential is
    H-stable (l_r < l_a: c_r l_r >= c_a l_a; l_r > l_a: c_r >= c_a). Continuous across
    l_r = l_a, so its zero contour is the boundary line."""
    c_r, l_r, c_a, l_a = (np.asarray(x, dtype=float) for x in (c_r, l_r, c_a, l_a))
    return np.log(c_r * np.minimum(l_r, l_a)) - np.log(c_a * l_a)


def _short(field: str) -> str:
    return field.split(".", 1)[1]


def _load(path):
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    meta = store_mod.read_metadata(path)
    return {c: table.column(c).to_pylist() for c in table.column_names}, meta


def _panels(cols, axes, x, y):
    """[(title, row indices)] over the values of the axes other than x and y."""
    n = len(cols[x])
    others = [a for a in axes if a not in (x, y)]
    if not others:
        return [("", list(range(n)))]
    combos: dict[tuple, list[int]] = {}
    for i in range(n):
        combos.setdefault(tuple(cols[a][i] for a in others), []).append(i)
    if len(combos) > MAX_PANELS:
        return [(f"all values of {', '.join(map(_short, others))}", list(range(n)))]
    return [(", ".join(f"{_short(a)} = {v:g}" for a, v in zip(others, key)), idx)
            for key, idx in sorted(combos.items())]


def _new_figure(n_panels):
    from matplotlib.figure import Figure

    ncols = min(n_panels, 3)
    nrows = math.ceil(n_panels / ncols)
    fig = Figure(figsize=(3.6 * ncols + 0.6, 3.2 * nrows), dpi=80, layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axs[n_panels:]:
        ax.set_visible(False)
    return fig, axs


def _log_scaled(cols, field, log_axes) -> bool:
    """Log scale for log-spaced axes, and for positive values spread over 20x or more."""
    if field in log_axes:
        return True
    vals = [v for v in cols.get(field, []) if v is not None]
    return bool(vals) and min(vals) > 0 and max(vals) / min(vals) >= 20


def _setup(ax, x, y, log_axes, title):
    from matplotlib.ticker import LogFormatterSciNotation, NullFormatter

    ax.set_xlabel(x)
    ax.set_ylabel(y)
    for field, axis, set_scale in ((x, ax.xaxis, ax.set_xscale), (y, ax.yaxis, ax.set_yscale)):
        if field in log_axes:
            set_scale("log")
            axis.set_major_formatter(LogFormatterSciNotation())
            axis.set_minor_formatter(NullFormatter())   # minor labels overlap
    if title:
        ax.set_title(title, fontsize=9)


def _marker_size(n):
    return float(np.clip(4000.0 / max(n, 1), 6.0, 120.0))


def _categorical(cols, meta, x, y, column, colours, rank, name):
    axes, log_axes = meta["axes"], set(meta.get("log_axes", []))
    panels = _panels(cols, axes, x, y)
    fig, axs = _new_figure(len(panels))
    for ax, (title, idx) in zip(axs, panels):
        # where points coincide (more axes than panels) the worst value is drawn last, on top
        idx = sorted(idx, key=lambda i: rank.get(cols[column][i], -1))
        s = _marker_size(len(idx))
        for value, colour in colours.items():
            sel = [i for i in idx if cols[column][i] == value]
            if sel:
                ax.scatter([cols[x][i] for i in sel], [cols[y][i] for i in sel], s=s,
                           c=colour, marker="s", label=str(value), linewidths=0)
        _setup(ax, x, y, log_axes, title)
    axs[0].legend(fontsize=7, loc="best", title=name, title_fontsize=7)
    return fig, panels, axs


def _boundary(ax, cols, meta, x, y, idx):
    """Draw the analytic H-stability boundary in the (x, y) plane of one panel."""
    base = meta.get("base", {}).get("potential", {})
    fixed = {f: base.get(_short(f)) for f in _POTENTIAL}
    for f in _POTENTIAL:   # the panel's own values of the other swept fields
        if f in cols and f not in (x, y):
            fixed[f] = cols[f][idx[0]]
    xs = np.array([cols[x][i] for i in idx], float)
    ys = np.array([cols[y][i] for i in idx], float)
    log_axes = set(meta.get("log_axes", []))
    gx = (np.geomspace if x in log_axes else np.linspace)(xs.min(), xs.max(), 400)
    gy = (np.geomspace if y in log_axes else np.linspace)(ys.min(), ys.max(), 400)
    X, Y = np.meshgrid(gx, gy)
    vals = {**{f: np.full_like(X, v) for f, v in fixed.items()}, x: X, y: Y}
    M = h_stability_margin(vals["potential.c_r"], vals["potential.l_r"],
                           vals["potential.c_a"], vals["potential.l_a"])
    if np.nanmin(M) < 0 < np.nanmax(M):
        limits = ax.get_xlim(), ax.get_ylim()
        ax.contour(X, Y, M, levels=[0.0], colors="k", linewidths=1.2)
        ax.set_xlim(*limits[0])   # contour() would clip the outer points' markers
        ax.set_ylim(*limits[1])
        ax.plot([], [], "k-", label="analytic boundary")


def _colour_map(cols, meta, x, y, column, label):
    axes, log_axes = meta["axes"], set(meta.get("log_axes", []))
    panels = _panels(cols, axes, x, y)
    fig, axs = _new_figure(len(panels))
    values = np.array([np.nan if v is None else v for v in cols[column]], float)
    finite = values[np.isfinite(values)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    mappable = None
    for ax, (title, idx) in zip(axs, panels):
        s = _marker_size(len(idx))
        xs = [cols[x][i] for i in idx]
        ys = [cols[y][i] for i in idx]
        v = values[idx]
        ok = np.isfinite(v)
        if (~ok).any():
            ax.scatter(np.array(xs)[~ok], np.array(ys)[~ok], s=s, c="#dddddd", marker="s",
                       linewidths=0, label="no value")
        if ok.any():
            mappable = ax.scatter(np.array(xs)[ok], np.array(ys)[ok], s=s, c=v[ok],
                                  cmap="viridis", vmin=vmin, vmax=vmax, marker="s",
                                  linewidths=0)
        _setup(ax, x, y, log_axes, title)
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axs[:len(panels)]), label=label, shrink=0.9)
    return fig


def phase_figures(path) -> dict[str, object]:
    """The phase diagrams of one results.parquet as ``{file name: matplotlib Figure}``."""
    cols, meta = _load(path)
    axes = [a for a in meta.get("axes", []) if a in cols]
    log_axes = [a for a in axes if _log_scaled(cols, a, set(meta.get("log_axes", [])))]
    meta = {**meta, "axes": axes, "log_axes": log_axes}
    figs: dict[str, object] = {}
    pairs = list(itertools.combinations(axes, 2))[:MAX_PAIRS]
    if len(axes) == 1:   # a one-axis sweep: the verdict against the axis
        pairs = []
    analyses = set(meta.get("analyses", []))
    for x, y in pairs:
        tag = f"{_short(x)}_{_short(y)}"
        fig, _, _ = _categorical(cols, meta, x, y, "verdict", _VERDICT_COLOURS,
                                 _VERDICT_RANK, "verdict")
        figs[f"verdict_{tag}.png"] = fig
        if (analyses & {"scalability", "scalability.verdict"}
                and "scalability.h_stable" in cols):
            fig, panels, axs = _categorical(
                cols, meta, x, y, "scalability.h_stable",
                {True: "#1f77b4", False: "#ff7f0e", None: "#bbbbbb"},
                {True: 0, None: 1, False: 2}, "H-stable")
            if x in _POTENTIAL and y in _POTENTIAL:
                for ax, (_, idx) in zip(axs, panels):
                    _boundary(ax, cols, meta, x, y, idx)
                axs[0].legend(fontsize=7, loc="best", title="H-stable", title_fontsize=7)
            figs[f"h_stability_{tag}.png"] = fig
        spacing = ("formation.min_spacing" if "formation" in analyses else
                   "pair.spacing" if "pair" in analyses else None)
        if spacing and spacing in cols:
            label = ("smallest spacing at the N-robot equilibrium" if spacing.startswith("form")
                     else "pair spacing r*")
            figs[f"spacing_{tag}.png"] = _colour_map(cols, meta, x, y, spacing, label)
    if (analyses & {"tracking", "tracking.analytic"} and "tracking.k" in axes and "tracking.gamma" in axes
            and "tracking.d" in cols):
        W = np.array(cols["reference.max_speed"], float)
        g = np.array(cols["tracking.gamma"], float)
        d = np.array([np.nan if v is None else v for v in cols["tracking.d"]], float)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(W > 0, d * g / W, np.nan)
        cols = {**cols, "tracking.d_over_W_gamma": list(ratio)}
        figs["tracking_d_k_gamma.png"] = _colour_map(cols, meta, "tracking.k",
                                                     "tracking.gamma",
                                                     "tracking.d_over_W_gamma",
                                                     "certified d / (W / gamma)")
    if len(axes) == 1:
        x = axes[0]
        from matplotlib.figure import Figure

        fig = Figure(figsize=(5, 2.2), dpi=80, layout="constrained")
        ax = fig.subplots()
        for value, colour in _VERDICT_COLOURS.items():
            sel = [i for i, v in enumerate(cols["verdict"]) if v == value]
            ax.scatter([cols[x][i] for i in sel], [value] * len(sel), c=colour, s=20)
        ax.set_xlabel(x)
        if x in set(meta.get("log_axes", [])):
            ax.set_xscale("log")
        figs[f"verdict_{_short(x)}.png"] = fig
    return figs


def write_figures(path, out_dir) -> list[str]:
    """Write every figure of :func:`phase_figures` to ``out_dir`` (each under a temporary
    name, then renamed); returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in phase_figures(path).items():
        with atomic_path(out / name, prefix=f".{name}-") as tmp:
            fig.savefig(tmp, format="png")
        written.append(str(out / name))
    return written


def main(argv=None) -> int:
    """``python -m cno_analysis.sweep.figures DIR|results.parquet [--out FIGDIR]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m cno_analysis.sweep.figures",
                                     description="Regenerate a sweep's phase diagrams from "
                                                 "its results.parquet alone.")
    parser.add_argument("results", help="sweep output directory or its results.parquet")
    parser.add_argument("--out", help="figure directory (default: figures/ beside the file)")
    args = parser.parse_args(argv)
    path = Path(args.results)
    if path.is_dir():
        path = path / store_mod.RESULTS
    if not path.is_file():
        print(f"{parser.prog}: {path}: no such file", file=sys.stderr)
        return 2
    written = write_figures(path, args.out or path.parent / "figures")
    print(f"wrote {len(written)} figures to {Path(written[0]).parent if written else '-'}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
