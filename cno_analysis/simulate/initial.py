"""The start of a run: the robots' initial states, drawn (with overlaps redrawn) or given
(docs/interface.md s. 3, ``scenario.initial_state`` / ``initial_region``)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError

__all__ = ["initial_state", "REDRAW_ROUNDS", "REDRAW_MAX_PACKING", "REDRAW_BRUTE_FORCE"]


#: Random sequential redraws of the start: rounds before giving up, and the packing fraction
#: N pi r^2 / area above which no round is tried (random sequential addition of disks jams at
#: about 0.547; well below it a few rounds suffice).
REDRAW_ROUNDS = 1000
REDRAW_MAX_PACKING = 0.4
#: After the first round, the robots just drawn are compared with everyone directly while
#: (robots drawn) x N is at most this many distances (cheaper than a new k-d tree).
REDRAW_BRUTE_FORCE = 200_000


def initial_state(params, rng: np.random.Generator) -> np.ndarray:
    """Initial (N, 3) state: ``scenario.initial_state``, else uniform in ``initial_region``
    with headings uniform in (-pi, pi].

    With ``scenario.redraw_overlaps`` (default), every robot of the random start that is closer
    than 2 ``robot_radius`` to a lower-numbered one is drawn again, uniformly in the region,
    after the headings; then, round by round, a redrawn robot that lands on another is drawn
    again, until no pair overlaps (physical robots cannot start overlapped; the paper gives no
    radius). The other robots keep the literal draw, bit for bit, and every robot its heading. Raises :class:`ParameterError` (``scenario.initial_region``) when the region cannot
    hold the robots (packing fraction above :data:`REDRAW_MAX_PACKING`, or no separated start
    after :data:`REDRAW_ROUNDS` rounds).
    """
    sc = params.scenario
    if sc.initial_state is not None:
        return np.array(sc.initial_state, dtype=float).reshape(-1, 3)
    n = params.formation.n_robots
    x0, x1, y0, y1 = sc.initial_region
    q = np.empty((n, 3))
    q[:, 0] = rng.uniform(x0, x1, n)
    q[:, 1] = rng.uniform(y0, y1, n)
    q[:, 2] = math.pi - rng.uniform(0.0, 2.0 * math.pi, n)
    gap = 2.0 * params.formation.robot_radius
    if sc.redraw_overlaps and n >= 2 and gap > 0:
        _redraw_overlaps(q, gap, sc.initial_region, rng)
    return q


def _redraw_overlaps(q: np.ndarray, gap: float, region, rng: np.random.Generator) -> None:
    """Redraw in place, round by round, a robot of every pair closer than ``gap`` (see
    :func:`initial_state`)."""
    from scipy.spatial import cKDTree

    x0, x1, y0, y1 = region
    n = q.shape[0]
    packing = n * math.pi * (0.5 * gap) * (0.5 * gap) / ((x1 - x0) * (y1 - y0))
    rule = (f"must hold n_robots = {n} robots of formation.robot_radius = {0.5 * gap:g} "
            f"without overlap for the random start")
    if packing > REDRAW_MAX_PACKING:
        raise ParameterError("scenario.initial_region", list(region),
                             f"{rule}: their packing fraction is {packing:.3g} > "
                             f"{REDRAW_MAX_PACKING:g} (enlarge the region, or set "
                             "scenario.redraw_overlaps = false)")
    moved = np.ones(n, dtype=bool)  # drawn in the last round (the first: everyone)
    for rnd in range(REDRAW_ROUNDS):
        if rnd == 0:
            pairs = cKDTree(q[:, :2]).query_pairs(gap, output_type="ndarray")
        else:
            # every overlap left involves a robot drawn in the last round (the others were
            # clear of each other): candidates around those only (a superset of the pairs
            # closer than gap, all of them kept by the exact test below: the same pairs)
            idx = np.flatnonzero(moved)
            if idx.size * n <= REDRAW_BRUTE_FORCE:
                d2 = ((q[idx, None, :2] - q[None, :, :2]) ** 2).sum(axis=-1)
                a, b = np.nonzero(d2 < gap * gap * (1.0 + 1e-9))
                a = idx[a]
            else:
                near = cKDTree(q[:, :2]).query_ball_point(q[idx, :2], gap * (1.0 + 1e-9))
                cnt = np.fromiter((len(x) for x in near), dtype=np.int64, count=idx.size)
                a = np.repeat(idx, cnt)
                b = np.fromiter((j for x in near for j in x), dtype=np.int64,
                                count=int(cnt.sum()))
            keep = a != b
            lo_hi = np.unique(np.minimum(a[keep], b[keep]) * n + np.maximum(a[keep], b[keep]))
            pairs = np.column_stack([lo_hi // n, lo_hi % n])
        if pairs.size:
            d = q[pairs[:, 0], :2] - q[pairs[:, 1], :2]
            pairs = pairs[np.einsum("ij,ij->i", d, d) < gap * gap]  # strict, as a collision
        if not pairs.size:
            return
        lo, hi = pairs.min(axis=1), pairs.max(axis=1)
        # a robot that has settled stays: of a pair, the one just drawn is drawn again (both
        # just drawn: the higher-numbered); so robots clear of every overlap never move
        bad = np.unique(np.where(moved[hi], hi, lo))
        moved[:] = False
        moved[bad] = True
        q[bad, 0] = rng.uniform(x0, x1, bad.size)
        q[bad, 1] = rng.uniform(y0, y1, bad.size)
    raise ParameterError("scenario.initial_region", list(region),
                         f"{rule}: no separated start after {REDRAW_ROUNDS} rounds of redraws "
                         f"(packing fraction {packing:.3g}; enlarge the region)")
