"""Figures of the analysis report (matplotlib lives only in :mod:`cno_analysis.report`).

Every function draws numbers it is given (computed by the analyses and gathered in
:mod:`cno_analysis.report.assemble`) and returns a :class:`matplotlib.figure.Figure`; none calls
``plt.show()`` or keeps global pyplot state. :func:`to_png` renders a figure to PNG bytes.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")  # noqa: E402  (headless; figures are only saved)
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle

__all__ = [
    "DPI",
    "to_png",
    "potential_and_force",
    "theorem1_region",
    "equilibrium_formation",
    "spacing_vs_n",
    "lyapunov_levels",
    "bounds_comparison",
    "unavailable",
]

#: PNG resolution of the report's figures: readable on screen, small enough to commit.
DPI = 80


def to_png(fig: Figure, dpi: int = DPI) -> bytes:
    """Render ``fig`` to PNG bytes: 256-colour palette (line art loses nothing visible and the
    file shrinks about threefold), metadata stripped so identical figures give identical files."""
    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", metadata={"Software": None})
    buf.seek(0)
    img = Image.open(buf).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    out = io.BytesIO()
    img.save(out, format="png", optimize=True)
    return out.getvalue()


def unavailable(title: str, reason: str) -> Figure:
    """A placeholder that says what is missing, for a figure whose analysis is not available."""
    fig = Figure(figsize=(6.0, 1.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.axis("off")
    ax.text(0.5, 0.6, title, ha="center", va="center", fontsize=11, weight="bold")
    ax.text(0.5, 0.25, f"not available: {reason}", ha="center", va="center", fontsize=9,
            wrap=True)
    return fig


def potential_and_force(r, u, f, *, r_star=None, sensing_distance=None, title="") -> Figure:
    """Pair energy u(r) and radial force f(r) = -u'(r) (eq. 6-7) with r* and s_d marked.

    Parameters
    ----------
    r, u, f : array_like, shape (M,)
        Distances, energies and radial forces (positive = repulsive).
    r_star : float, optional
        Equilibrium spacing.
    sensing_distance : float, optional
        s_d; the force is drawn as 0 beyond it (the cut-off).
    """
    r, u, f = (np.asarray(a, dtype=float) for a in (r, u, f))
    fig = Figure(figsize=(9.0, 3.4))
    ax_u, ax_f = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ax_u.plot(r, u, color="C0", lw=1.8)
    ax_u.set(xlabel="distance r", ylabel="u(r)", title="pair energy u(r)")
    sensed_f = f.copy()
    if sensing_distance is not None and np.isfinite(sensing_distance):
        sensed_f[r >= sensing_distance] = 0.0
    ax_f.plot(r, f, color="0.7", lw=1.0, ls="--", label="without cut-off")
    ax_f.plot(r, sensed_f, color="C3", lw=1.8, label="with cut-off s_d")
    ax_f.axhline(0.0, color="k", lw=0.6)
    ax_f.set(xlabel="distance r", ylabel="f(r) = -u'(r)  (> 0 repels)",
             title="radial pair force (eq. 7)")
    for ax in (ax_u, ax_f):
        if r_star is not None:
            ax.axvline(r_star, color="C2", lw=1.2, label=f"r* = {r_star:.4g}")
        if sensing_distance is not None and np.isfinite(sensing_distance) and \
                sensing_distance <= r[-1]:
            ax.axvline(sensing_distance, color="C1", lw=1.2, ls=":",
                       label=f"s_d = {sensing_distance:.4g}")
        ax.grid(alpha=0.3)
    ax_f.legend(fontsize=8, loc="upper right")
    ax_u.legend(fontsize=8, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def theorem1_region(panels, *, point=None, title="") -> Figure:
    """Regions in the (c_r/c_a, l_r/l_a) plane, side by side (Theorem 1's, H-stability's).

    Parameters
    ----------
    panels : list of (x, y, mask, name, colour)
        ``x`` (nx,) grid of c_r/c_a, ``y`` (ny,) grid of l_r/l_a (log-spaced), ``mask``
        (ny, nx) bool: where the condition holds. Each grid point is drawn as one cell.
    point : (float, float), optional
        The parameter set, marked.
    """
    fig = Figure(figsize=(4.4 * len(panels) + 0.4, 3.8))
    for k, (x, y, mask, name, colour) in enumerate(panels):
        x, y, mask = np.asarray(x, float), np.asarray(y, float), np.asarray(mask, bool)
        ax = fig.add_subplot(1, len(panels), k + 1)
        # One cell per analysed parameter set: the resolution of the map is visible, nothing
        # between the samples is interpolated.
        from matplotlib.colors import ListedColormap

        ax.pcolormesh(x, y, mask.astype(float), shading="nearest", vmin=0.0, vmax=1.0,
                      cmap=ListedColormap(["white", colour]), alpha=0.45)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set(xlabel="c_r / c_a", ylabel="l_r / l_a", title=name)
        if point is not None:
            ax.plot([point[0]], [point[1]], marker="*", ms=14, color="k", mfc="gold",
                    label="this parameter set", linestyle="none")
            ax.legend(fontsize=8, loc="lower right")
        ax.grid(alpha=0.3, which="both")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def equilibrium_formation(positions, eigenvalues, *, sensing_distance=None, robot_radius=0.0,
                          reference=(0.0, 0.0), title="") -> Figure:
    """The N-robot equilibrium (left) and the Hessian spectrum of Phi there (right).

    Parameters
    ----------
    positions : array_like, shape (N, 2)
    eigenvalues : array_like, shape (K,) or None
        Hessian eigenvalues (sorted or not); ``None`` when the spectrum is not available.
    """
    P = np.asarray(positions, float)
    fig = Figure(figsize=(9.0, 3.8))
    ax = fig.add_subplot(1, 2, 1)
    if sensing_distance is not None and np.isfinite(sensing_distance) and len(P) > 1:
        d = np.linalg.norm(P[:, None] - P[None], axis=-1)
        i, j = np.nonzero(np.triu(d < sensing_distance, 1))
        if len(i) <= 4000:
            for a, b in zip(i, j):
                ax.plot(P[[a, b], 0], P[[a, b], 1], color="0.85", lw=0.5, zorder=1)
    for p in P:
        if robot_radius > 0:
            ax.add_patch(Circle(p, robot_radius, facecolor="none", edgecolor="0.4", lw=0.6))
    ax.plot(P[:, 0], P[:, 1], "o", color="k", ms=4 if len(P) <= 200 else 1.5, zorder=3)
    ax.plot([reference[0]], [reference[1]], "+", color="C3", ms=12, mew=2, label="P_r")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x", ylabel="y", title=f"equilibrium of (eq. 10), N = {len(P)}")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    ax2 = fig.add_subplot(1, 2, 2)
    if eigenvalues is None:
        ax2.axis("off")
        ax2.text(0.5, 0.5, "Hessian spectrum not available", ha="center")
    else:
        ev = np.sort(np.asarray(eigenvalues, float))
        colours = np.where(ev < 0, "C3", "C0")
        ax2.scatter(np.arange(len(ev)), ev, s=8, c=colours)
        ax2.set(xlabel="index", ylabel="eigenvalue", title="Hessian of Phi at the equilibrium")
        if ev.size and ev.min() > 0:
            ax2.set_yscale("log")
        else:
            ax2.axhline(0.0, color="k", lw=0.6)
        ax2.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def spacing_vs_n(series, *, robot_radius=None, r_star=None, title="") -> Figure:  # noqa: C901
    """Equilibrium spacing against the number of robots.

    Parameters
    ----------
    series : list of dict
        Each ``{"label": str, "n": [...], "min_spacing": [...], "mean_nearest_spacing": [...]}``.
    robot_radius : float, optional
        ``2 * robot_radius`` is drawn: below it robots overlap.
    """
    fig = Figure(figsize=(6.4, 3.8))
    ax = fig.add_subplot(1, 1, 1)
    for k, s in enumerate(series):
        n = np.asarray(s["n"], float)
        ok = np.asarray(s.get("converged", [True] * len(n)), bool)
        mean = np.asarray(s["mean_nearest_spacing"], float)
        low = np.asarray(s["min_spacing"], float)
        ax.plot(n, mean, "-", color=f"C{k}", lw=1.2, label=f"{s['label']}: mean nearest")
        ax.plot(n, low, "--", color=f"C{k}", lw=1.0, alpha=0.7, label=f"{s['label']}: minimum")
        for y, marker in ((mean, "o"), (low, "s")):
            ax.plot(n[ok], y[ok], marker, color=f"C{k}", ms=4, linestyle="none")
            ax.plot(n[~ok], y[~ok], marker, mfc="none", mec=f"C{k}", ms=5, linestyle="none")
    if robot_radius:
        ax.axhline(2 * robot_radius, color="C3", lw=1.2, ls=":", label="2 robot_radius (contact)")
    if r_star is not None:
        ax.axhline(r_star, color="C2", lw=1.0, ls="-.", label=f"pair spacing r* = {r_star:.3g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ns = sorted({int(n) for s in series for n in s["n"]})
    if ns:
        from matplotlib.ticker import FixedLocator, NullLocator

        ax.xaxis.set_major_locator(FixedLocator(ns))
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xticklabels([str(n) for n in ns])
    ax.set(xlabel="number of robots N", ylabel="spacing", title="equilibrium spacing vs N")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def lyapunov_levels(grid_x, grid_y, values, level, trajectories, *, xlabel="rho",
                    ylabel="dphi", bound_box=None, band=None, title="") -> Figure:
    """Level sets of a certified Lyapunov function with simulated error trajectories inside.

    Parameters
    ----------
    grid_x, grid_y : array_like, shape (nx,), (ny,)
    values : array_like, shape (ny, nx)
        V on the grid.
    level : float
        The certified invariant level (drawn bold).
    trajectories : list of array_like, shape (T, 2)
        Simulated (x, y) error paths.
    bound_box : (d, delta), optional
        The ultimate bounds, drawn as a box.
    band : float, optional
        The certificate's region |y| <= band, drawn dashed.
    """
    fig = Figure(figsize=(6.0, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    V = np.asarray(values, float)
    vmax = float(np.nanmax(V)) if np.isfinite(V).any() else 1.0
    levels = sorted({level * f for f in (0.25, 0.5, 1.0, 2.0, 4.0) if level * f < vmax} | {level})
    cs = ax.contour(grid_x, grid_y, V, levels=levels, colors="0.5", linewidths=0.7)
    ax.clabel(cs, fontsize=6, fmt="%.3g")
    ax.contour(grid_x, grid_y, V, levels=[level], colors="C0", linewidths=2.0)
    for k, tr in enumerate(trajectories):
        tr = np.asarray(tr, float)
        ax.plot(tr[:, 0], tr[:, 1], color="C3", lw=0.8, alpha=0.8,
                label="simulated errors" if k == 0 else None)
        ax.plot(tr[-1:, 0], tr[-1:, 1], "o", color="C3", ms=3)
    if band is not None:
        for sgn in (-1, 1):
            ax.axhline(sgn * band, color="C1", lw=1.0, ls="--",
                       label="certificate's region" if sgn > 0 else None)
    if bound_box is not None:
        d, delta = bound_box
        ax.plot([0, d, d, 0, 0], [-delta, -delta, delta, delta, -delta], color="C2", lw=1.2,
                ls="--", label=f"d = {d:.3g}, delta = {delta:.3g}")
    ax.set_xlim(float(np.min(grid_x)), float(np.max(grid_x)))
    ax.set_ylim(float(np.min(grid_y)), float(np.max(grid_y)))
    ax.set(xlabel=xlabel, ylabel=ylabel, title="certified level set (bold) and simulated errors")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def bounds_comparison(methods, *, simulated_rho=None, simulated_dphi=None, title="") -> Figure:
    """The certified d and delta of each method beside the simulated worst case.

    Parameters
    ----------
    methods : list of dict
        Each ``{"method": str, "d": float|None, "delta": float|None, "status": str}``.
    simulated_rho, simulated_dphi : float, optional
        Worst simulated lim sup rho and |dphi|.
    """
    fig = Figure(figsize=(9.0, 3.4))
    for k, (key, sim, label) in enumerate((("d", simulated_rho, "d (bound on rho)"),
                                           ("delta", simulated_dphi, "delta (bound on |dphi|)"))):
        ax = fig.add_subplot(1, 2, k + 1)
        names = [m["method"] for m in methods]
        vals = [m.get(key) for m in methods]
        ok = [isinstance(v, (int, float)) and np.isfinite(v) for v in vals]
        heights = [float(v) if good else 0.0 for v, good in zip(vals, ok)]
        colours = ["C0" if m.get("status") == "pass" else "0.7" for m in methods]
        ax.bar(range(len(names)), heights, color=colours)
        for i, good in enumerate(ok):
            ax.text(i, heights[i], f"{heights[i]:.3g}" if good else "n/a", ha="center",
                    va="bottom", fontsize=7)
        if sim is not None and np.isfinite(sim):
            ax.axhline(sim, color="C3", lw=1.4, ls="--", label=f"simulated worst {sim:.3g}")
            ax.legend(fontsize=8)
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=20, fontsize=8)
        ax.set(title=label)
        ax.grid(alpha=0.3, axis="y")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
