"""The paper's Fig. 3: one robot among three fixed neighbours, as a basin map.

Fig. 3 (Sec. 3.1) places three robots at (0, 0), (0.45, 0), (0, -0.45), starts a fourth from
many points of 0 < x < 1.7, -1.7 < y < 0 and reports that it "arrives a point around
(0.5, 0.5)". Here the fourth robot follows the formation force of (eq. 7) alone (the gradient
flow dP/dt = F(P) = -grad V(P), V(P) = sum_j u(|P - P_j|) over sensed neighbours), which is
what an ideally tracking robot does when its desired point is P + alpha1 F (Theorem 1's
setting, no reference pull). Every trajectory is integrated to rest, its end point polished
by Newton's method on grad V = 0, and the end points grouped: the basin map.

Note that (0.5, 0.5) lies outside the start region and on the far side of the neighbours; the
map reports what the robot actually reaches, and its distance to both (0.5, 0.5) and the
mirror image (0.5, -0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from ..model import numeric as num
from ..params import PotentialParams, require_section
from .phi import eval_pairs

__all__ = ["NEIGHBOURS", "PAPER_POINT", "START_REGION", "Endpoint", "BasinMap", "basin_map",
           "settle"]

#: Fixed neighbours of Fig. 3 (Sec. 3.1 text).
NEIGHBOURS = np.array([[0.0, 0.0], [0.45, 0.0], [0.0, -0.45]])
#: The final point the paper reports ("around (0.5, 0.5)", Sec. 3.1).
PAPER_POINT = (0.5, 0.5)
#: 0 < x < 1.7, -1.7 < y < 0 (Sec. 3.1).
START_REGION = (0.0, 1.7, -1.7, 0.0)
#: End points closer than this are the same equilibrium (Newton leaves them ~1e-12 apart).
MERGE_TOL = 1e-6
#: Residual |grad V| required of a polished end point (forces here are O(1-10)).
FIG3_GRAD_TOL = 1e-10


def _force(P: np.ndarray, potential, neighbours: np.ndarray):
    """Force on each of M robots P (M, 2) from the fixed neighbours, and its Jacobian."""
    m, k = P.shape[0], neighbours.shape[0]
    d = (P[:, None, :] - neighbours[None, :, :]).reshape(-1, 2)
    u, f, jac = eval_pairs(d, num.theta(potential))
    sensed = np.einsum("ij,ij->i", d, d) < potential.sensing_distance * potential.sensing_distance
    f = f * sensed[:, None]
    jac = jac * sensed[:, None, None]
    u = u * sensed
    return (u.reshape(m, k).sum(1), f.reshape(m, k, 2).sum(1),
            jac.reshape(m, k, 2, 2).sum(1), sensed.reshape(m, k).sum(1))


def settle(starts, potential, neighbours=NEIGHBOURS, t_final: float = 200.0):
    """Integrate dP/dt = F(P) from every start (M, 2) to ``t_final``, then Newton-polish.

    Returns end points (M, 2), residual |F| (M,), Hessian eigenvalues of V (M, 2) and the number
    of neighbours sensed at the start (M,).
    """
    P0 = np.asarray(starts, dtype=float)
    m = P0.shape[0]

    def rhs(_t, y):
        return _force(y.reshape(m, 2), potential, neighbours)[1].ravel()

    sol = solve_ivp(rhs, (0.0, t_final), P0.ravel(), method="RK45", rtol=1e-9, atol=1e-12)
    P = sol.y[:, -1].reshape(m, 2)
    for _ in range(20):  # Newton on F(P) = 0 (the Hessian of V is -dF/dP)
        _, F, J, ns = _force(P, potential, neighbours)
        active = (np.linalg.norm(F, axis=1) > FIG3_GRAD_TOL) & (ns > 0)
        if not active.any():
            break
        det = np.linalg.det(J[active])
        ok = np.abs(det) > 1e-12
        idx = np.nonzero(active)[0][ok]
        P[idx] -= np.linalg.solve(J[idx], F[idx][:, :, None])[:, :, 0]
    _, F, J, _ = _force(P, potential, neighbours)
    eig = np.linalg.eigvalsh(-J)
    ns0 = _force(P0, potential, neighbours)[3]
    return P, np.linalg.norm(F, axis=1), eig, ns0


@dataclass(frozen=True)
class Endpoint:
    """One equilibrium reached in Fig. 3's experiment."""

    point: tuple[float, float]
    count: int
    residual: float
    hessian_eigenvalues: tuple[float, float]
    minimum: bool
    moved: bool
    distances_to_neighbours: tuple[float, ...]
    distance_to_paper_point: float
    distance_to_mirror_point: float

    def to_dict(self) -> dict:
        return {"point": list(self.point), "count": self.count, "residual": self.residual,
                "hessian_eigenvalues": list(self.hessian_eigenvalues), "minimum": self.minimum,
                "moved": self.moved,
                "distances_to_neighbours": list(self.distances_to_neighbours),
                "distance_to_paper_point": self.distance_to_paper_point,
                "distance_to_mirror_point": self.distance_to_mirror_point}


@dataclass(frozen=True)
class BasinMap:
    """Result of :func:`basin_map`.

    Attributes
    ----------
    starts : ndarray (M, 2)
    finals : ndarray (M, 2)
    labels : ndarray (M,)
        Index into ``endpoints`` (-1: the robot sensed no neighbour and never moved).
    endpoints : list[Endpoint]
        Distinct equilibria reached by a robot that moved, most frequent first.
    stuck : int
        Starts beyond s_d of every neighbour: F = 0 there, the robot stays put.
    paper_point_reached : bool
        Some end point lies within 0.05 of (0.5, 0.5).
    """

    starts: np.ndarray
    finals: np.ndarray
    labels: np.ndarray
    endpoints: list[Endpoint] = field(default_factory=list)
    stuck: int = 0
    paper_point_reached: bool = False
    status: str = "pass"
    message: str = ""

    def to_dict(self) -> dict:
        return {"n_starts": int(self.starts.shape[0]), "stuck": self.stuck,
                "endpoints": [e.to_dict() for e in self.endpoints],
                "paper_point": list(PAPER_POINT),
                "paper_point_reached": self.paper_point_reached,
                "status": self.status, "message": self.message}


def basin_map(potential: PotentialParams, nx: int = 17, ny: int = 17,
              neighbours: ArrayLike = NEIGHBOURS,
              region: tuple[float, float, float, float] = START_REGION,
              t_final: float = 200.0) -> BasinMap:
    """Where the Fig. 3 robot settles from an ``nx`` x ``ny`` grid of starts inside ``region``.

    Parameters
    ----------
    potential : PotentialParams
        The paper's figure uses the Fig. 5 set (c_a = l_a = c_r = 1, l_r = 0.1) as far as the
        text says; s_d is taken from ``potential``.
    nx, ny : int
        Grid of starts, open interval: x_k = xmin + (k + 1/2) (xmax - xmin)/nx.
    neighbours : array_like, shape (M, 2)
        The fixed neighbours (default the figure's three, Sec. 3.1).
    region : (xmin, xmax, ymin, ymax)
        Where the starts lie (default the figure's 0 < x < 1.7, -1.7 < y < 0).
    t_final : float
        Integration time of the gradient flow P' = F(P) (eq. 7 summed over the neighbours).

    Returns
    -------
    BasinMap
        Starts, end points, their labels, the distinct ``endpoints`` (most frequent first), the
        ``stuck`` starts beyond s_d, and whether the paper's (0.5, 0.5) is reached.

    Raises
    ------
    ParameterError
        ``potential`` is not a :class:`~cno_analysis.params.PotentialParams` (pass
        ``params.potential``, not the whole set).

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> bm = basin_map(DEFAULT.potential, 5, 5)
    >>> bm.paper_point_reached
    False
    """
    require_section(potential, "potential")
    xmin, xmax, ymin, ymax = region
    xs = xmin + (np.arange(nx) + 0.5) * (xmax - xmin) / nx
    ys = ymin + (np.arange(ny) + 0.5) * (ymax - ymin) / ny
    X, Y = np.meshgrid(xs, ys)
    starts = np.column_stack([X.ravel(), Y.ravel()])
    finals, res, eig, ns0 = settle(starts, potential, np.asarray(neighbours), t_final)
    moved = ns0 > 0
    labels = np.full(starts.shape[0], -1)
    reps: list[int] = []
    for idx in np.nonzero(moved)[0]:
        for lab, r in enumerate(reps):
            if np.linalg.norm(finals[idx] - finals[r]) < MERGE_TOL:
                labels[idx] = lab
                break
        else:
            labels[idx] = len(reps)
            reps.append(idx)
    endpoints = []
    for lab, r in enumerate(reps):
        p = finals[r]
        members = labels == lab
        endpoints.append(Endpoint(
            point=(float(p[0]), float(p[1])), count=int(members.sum()),
            residual=float(res[members].max()),
            hessian_eigenvalues=(float(eig[r, 0]), float(eig[r, 1])),
            minimum=bool(eig[r, 0] > 0), moved=True,
            distances_to_neighbours=tuple(float(np.linalg.norm(p - q)) for q in neighbours),
            distance_to_paper_point=float(math.dist(p, PAPER_POINT)),
            distance_to_mirror_point=float(math.dist(p, (PAPER_POINT[0], -PAPER_POINT[1])))))
    order = sorted(range(len(endpoints)), key=lambda k: -endpoints[k].count)
    remap = {old: new for new, old in enumerate(order)}
    labels = np.array([remap.get(int(lab), -1) for lab in labels])
    endpoints = [endpoints[k] for k in order]
    bad = [e for e in endpoints if e.residual > FIG3_GRAD_TOL]
    status = "inconclusive" if bad else "pass"
    msg = (f"{len(bad)} end point(s) with |F| > {FIG3_GRAD_TOL:g}" if bad else
           f"{len(endpoints)} distinct end point(s); {int((~moved).sum())} start(s) sensed no "
           "neighbour and stayed put")
    return BasinMap(starts, finals, labels, endpoints, int((~moved).sum()),
                    any(e.distance_to_paper_point < 0.05 for e in endpoints), status, msg)
