"""Figures of a simulation run (matplotlib lives only in :mod:`cno_analysis.report`).

Every function takes a :class:`~cno_analysis.simulate.SimulationResult` and returns a
:class:`matplotlib.figure.Figure` (never shows it). The numbers drawn come from the result.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # noqa: E402  (headless; figures are only saved)
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

__all__ = ["trajectories", "spacing", "animation", "save_animation", "close"]


def _obstacles(ax, params) -> None:
    for ob in getattr(params, "obstacles", ()) or ():
        if ob.type == "circle":
            ax.add_patch(Circle(ob.center, ob.radius, facecolor="0.85", edgecolor="0.3",
                                hatch="//", zorder=1))
        else:
            w, h = ob.max[0] - ob.min[0], ob.max[1] - ob.min[1]
            ax.add_patch(Rectangle(ob.min, w, h, facecolor="0.85", edgecolor="0.3",
                                   hatch="//", zorder=1))


def _limits(result):
    pts = [result.state[..., :2].reshape(-1, 2), result.reference]
    for ob in getattr(result.params, "obstacles", ()) or ():
        if ob.type == "circle":
            c = np.asarray(ob.center)
            pts.append(np.array([c - ob.radius, c + ob.radius]))
        else:
            pts.append(np.array([ob.min, ob.max]))
    allp = np.vstack(pts)
    allp = allp[np.isfinite(allp).all(axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.05 * max(float(np.max(hi - lo)), 1.0)
    return lo - pad, hi + pad


def trajectories(result, *, max_tracks: int = 200) -> Figure:
    """The run in the paper's style (Fig. 4-6): reference path bold, robot paths thin,
    initial robots grey circles, final robots black circles, obstacles hatched."""
    fig = Figure(figsize=(6.4, 5.2))
    ax = fig.add_subplot(1, 1, 1)
    _obstacles(ax, result.params)
    n = result.state.shape[1]
    ref = result.reference
    if np.ptp(ref, axis=0).max() > 0:
        ax.plot(ref[:, 0], ref[:, 1], color="k", lw=2.5, label="reference path", zorder=2)
    else:
        ax.plot(ref[:1, 0], ref[:1, 1], "+", color="k", ms=14, mew=2.5,
                label="reference point", zorder=5)
    step = max(1, n // max_tracks)
    for i in range(0, n, step):
        ax.plot(result.state[:, i, 0], result.state[:, i, 1], color="0.55", lw=0.6, zorder=2)
    ms = 6 if n <= 200 else 2
    ax.plot(result.state[0, :, 0], result.state[0, :, 1], "o", mfc="none", mec="0.6", ms=ms,
            label=f"initial (t = {result.t[0]:g})", zorder=3)
    ax.plot(result.state[-1, :, 0], result.state[-1, :, 1], "o", mfc="none", mec="k", ms=ms,
            mew=1.5, label=f"final (t = {result.t[-1]:g})", zorder=4)
    if getattr(getattr(result.params, "leader", None), "enabled", False):
        ax.plot(result.state[:, 0, 0], result.state[:, 0, 1], color="k", lw=1.0, ls="--",
                zorder=3)
        ax.plot(result.state[-1, 0, 0], result.state[-1, 0, 1], "s", color="k", ms=ms + 1,
                label="leader (robot 0)", zorder=5)
    lo, hi = _limits(result)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    title = f"{n} robots"
    if result.status != "ok":
        title += f" ({result.status})"
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def spacing(result) -> Figure:
    """Smallest pair distance (every sample) and mean nearest spacing (every frame) over time,
    with the collision distance 2 robot_radius."""
    fig = Figure(figsize=(6.4, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(result.sample_t, result.min_distance_t, color="k", lw=1.2,
            label="smallest pair distance")
    ax.plot(result.t, result.mean_nearest_t, color="0.5", lw=1.2, ls="--",
            label="mean nearest-neighbour distance")
    r = getattr(getattr(result.params, "formation", None), "robot_radius", 0.0)
    if r > 0:
        ax.axhline(2 * r, color="tab:red", lw=0.8, ls=":", label="collision (2 robot_radius)")
    ax.set_xlabel("t")
    ax.set_ylabel("distance")
    ax.set_ylim(bottom=0)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def animation(result, *, frames: int = 60, max_robots: int = 2000):
    """A :class:`matplotlib.animation.FuncAnimation` of the robots over the run."""
    from matplotlib.animation import FuncAnimation

    fig = plt.figure(figsize=(5.2, 4.4), dpi=72)
    ax = fig.add_subplot(1, 1, 1)
    _obstacles(ax, result.params)
    ax.plot(result.reference[:, 0], result.reference[:, 1], color="k", lw=2.0)
    lo, hi = _limits(result)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    n = result.state.shape[1]
    idx = np.arange(0, n, max(1, n // max_robots))
    dots, = ax.plot([], [], "o", mfc="none", mec="k", ms=5)
    target, = ax.plot([], [], "x", color="tab:blue", ms=6)
    label = ax.set_title("")
    picks = np.unique(np.linspace(0, len(result.t) - 1, min(frames, len(result.t))).astype(int))

    def draw(f):
        dots.set_data(result.state[f, idx, 0], result.state[f, idx, 1])
        target.set_data([result.reference[f, 0]], [result.reference[f, 1]])
        label.set_text(f"t = {result.t[f]:.2f}")
        return dots, target, label

    return FuncAnimation(fig, draw, frames=picks, blit=False)


def save_animation(result, path, *, fps: int = 20) -> None:
    """Write the animation as a GIF (matplotlib's PillowWriter)."""
    from matplotlib.animation import PillowWriter

    anim = animation(result)
    try:
        anim.save(str(path), writer=PillowWriter(fps=fps))
    finally:
        plt.close(anim._fig)


def close(fig) -> None:
    """Release a figure made here (Figure objects are not registered with pyplot)."""
    fig.clear()
