"""Shared helpers of the claim scripts that rest on simulations (not a claim script itself).

Everything here measures a :class:`~cno_analysis.simulate.SimulationResult` the simulator
returned; nothing simulates or models anything on its own.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def example(name: str):
    """The scenario ``examples/<name>.toml`` as Params, or None when the file does not exist."""
    from cno_analysis import params

    path = EXAMPLES / f"{name}.toml"
    return params.load(path) if path.exists() else None


def simulator():
    """:func:`cno_analysis.simulate.simulate`, or the reason it is not available."""
    try:
        from cno_analysis.simulate import simulate
    except ImportError as exc:
        return None, f"the simulator is not available: {exc}"
    return simulate, ""


def components(P: np.ndarray, radius: float) -> int:
    """Number of connected components of the graph 'closer than ``radius``' on positions P."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(P)
    if n <= 1:
        return n
    pairs = cKDTree(P).query_pairs(radius, output_type="ndarray")
    g = csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return int(connected_components(g, directed=False)[0])


def centroid_error(result) -> np.ndarray:
    """|mean_i P_i(t) - P_r(t)| at every recorded frame; shape (T,)."""
    return np.linalg.norm(result.state[:, :, :2].mean(axis=1) - result.reference, axis=1)


def tracking_error(result) -> np.ndarray:
    """rho_i(t) = |P_d,i - P_i| at every frame; shape (T, N)."""
    return np.linalg.norm(result.desired - result.state[:, :, :2], axis=2)


def principal_extents(P: np.ndarray) -> tuple[float, float]:
    """Standard deviations of the positions along their principal axes (major, minor)."""
    X = P - P.mean(axis=0)
    ev = np.sort(np.linalg.eigvalsh(X.T @ X / max(len(P), 1)))[::-1]
    return float(np.sqrt(max(ev[0], 0.0))), float(np.sqrt(max(ev[1], 0.0)))


def run_summary(result) -> dict:
    """The run's summary.json plus status, for evidence."""
    return {"status": result.status, "message": result.message, **result.summary}


def max_penetration(P: np.ndarray, obstacles) -> float:
    """Deepest point of any recorded position inside an obstacle (0 when none is inside):
    the distance from the position to the obstacle's boundary. ``P`` has shape (..., 2)."""
    X = np.asarray(P, float).reshape(-1, 2)
    depth = np.zeros(len(X))
    for ob in obstacles:
        if ob.type == "circle":
            d = ob.radius - np.linalg.norm(X - np.asarray(ob.center), axis=1)
        else:
            lo, hi = np.asarray(ob.min), np.asarray(ob.max)
            d = np.min(np.column_stack([X - lo, hi - X]), axis=1)
        depth = np.maximum(depth, d)
    return float(depth.max()) if len(depth) else 0.0
