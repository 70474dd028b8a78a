"""Check, from your own test suite, that the simulator settles at the analytic spacing.

Example
-------
In ``tests/test_my_swarm.py``::

    from cno_analysis.params import load
    from cno_analysis.testing.spacing import assert_spacing_matches_simulation

    def test_my_parameters_settle_where_the_analysis_says():
        params = load("my_swarm.toml")
        assert_spacing_matches_simulation(params, n_robots=20, rtol=0.05)

The helper runs the simulator (:func:`cno_analysis.simulate.simulate`) with a static reference
at ``reference.position``, solves the equilibrium of (eq. 10) (:func:`cno_analysis.formation.
equilibrium.solve_equilibrium`, multi-start plus the simulation's own initial positions as one
more start) and compares: for N <= 4 every sorted pair distance within ``atol``; for larger N
the median nearest-neighbour spacing within ``rtol``. On disagreement it raises
:class:`AssertionError` with both sets of numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..formation import equilibrium as eqm
from ..params import Params, require_params

__all__ = ["SpacingComparison", "compare_spacing_with_simulation",
           "assert_spacing_matches_simulation"]


@dataclass(frozen=True)
class SpacingComparison:
    """Numbers of one analytic-vs-simulated spacing comparison.

    Attributes
    ----------
    n_robots : int
    simulated_pair_distances, equilibrium_pair_distances : ndarray
        Sorted pair distances (final frame / equilibrium).
    simulated_median_nearest, equilibrium_median_nearest : float
    simulated_min_spacing, equilibrium_min_spacing : float
    max_pair_distance_error : float
        max |sorted simulated - sorted equilibrium| pair distance.
    median_relative_error : float
    equilibrium_status, simulation_status : str
    final_speed : float
        Largest |dP/dt| over the last recorded frames: how nearly the simulation is at rest.
    """

    n_robots: int
    simulated_pair_distances: np.ndarray
    equilibrium_pair_distances: np.ndarray
    simulated_median_nearest: float
    equilibrium_median_nearest: float
    simulated_min_spacing: float
    equilibrium_min_spacing: float
    max_pair_distance_error: float
    median_relative_error: float
    equilibrium_status: str
    simulation_status: str
    final_speed: float
    equilibrium_phi: float
    simulated_phi: float

    def summary(self) -> str:
        return (f"N = {self.n_robots}: simulated median nearest spacing "
                f"{self.simulated_median_nearest:.6g}, equilibrium {self.equilibrium_median_nearest:.6g} "
                f"(relative error {self.median_relative_error:.3g}); min spacing simulated "
                f"{self.simulated_min_spacing:.6g}, equilibrium {self.equilibrium_min_spacing:.6g}; "
                f"max sorted pair-distance error {self.max_pair_distance_error:.3g}; "
                f"Phi simulated {self.simulated_phi:.10g}, equilibrium {self.equilibrium_phi:.10g}; "
                f"equilibrium {self.equilibrium_status}, simulation {self.simulation_status}, "
                f"final speed {self.final_speed:.3g}")


def _pair_distances(P: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(P.shape[0], 1)
    return np.sort(np.linalg.norm(P[i] - P[j], axis=1))


def compare_spacing_with_simulation(params: Params, *, n_robots: int | None = None,
                                    duration: float | None = None, seed: int | None = None,
                                    n_starts: int | None = None) -> SpacingComparison:
    """Simulate ``params`` and solve its equilibrium; return the numbers (no assertion).

    Parameters
    ----------
    params : Params
        Reference type must be ``"static"`` (the equilibrium of eq. 10 needs a fixed P_r).
    n_robots, duration, seed : optional
        Override ``formation.n_robots``, ``scenario.duration``, ``scenario.seed``.
    n_starts : int, optional
        Multi-start count of the solver (its default when None).

    Returns
    -------
    SpacingComparison
        The simulated and the equilibrium spacings (min, median nearest, sorted pair
        distances for N <= 4), Phi of both, their statuses; ``summary()`` says it in one line.

    Raises
    ------
    ValueError
        ``reference.type`` is not ``"static"``.
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`, or an override breaks
        a rule.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> c = compare_spacing_with_simulation(DEFAULT, n_robots=3, duration=20.0)
    >>> round(c.simulated_min_spacing, 5), round(c.equilibrium_min_spacing, 5)   # n3_spacing
    (0.46619, 0.46619)
    """
    from ..simulate import simulate  # imported here: the simulator is the independent witness

    params = require_params(params)

    form = {} if n_robots is None else {"n_robots": int(n_robots)}
    scen = {}
    if duration is not None:
        scen["duration"] = float(duration)
    if seed is not None:
        scen["seed"] = int(seed)
    p = params.replace(**({"formation": form} if form else {}),
                       **({"scenario": scen} if scen else {}))
    if p.reference.type != "static":
        raise ValueError(f"`reference.type` must be 'static' for an equilibrium, got "
                         f"{p.reference.type!r}")
    sim = simulate(p)
    P_sim = np.asarray(sim.state[-1, :, :2], dtype=float)
    n = P_sim.shape[0]
    ref = tuple(p.reference.position)
    gen = eqm.initial_configurations(n, p.potential, n_starts or (4 if n <= 100 else 1),
                                     p.scenario.seed, ref)
    eq = eqm.solve_equilibrium(p.potential, n, p.formation.alpha1, ref,
                               starts=gen + [np.asarray(sim.state[0, :, :2], dtype=float)],
                               spectrum=False)
    d_sim = _pair_distances(P_sim)
    d_eq = _pair_distances(eq.positions)
    s_sim = eqm.spacing_stats(P_sim)
    dt = float(sim.t[-1] - sim.t[-2]) if len(sim.t) > 1 else math.inf
    speed = float(np.max(np.linalg.norm(sim.state[-1, :, :2] - sim.state[-2, :, :2], axis=1))
                  / dt) if len(sim.t) > 1 else math.inf
    phi_sim = eqm.phi_terms(P_sim, p.potential, p.formation.alpha1, ref, hessian=False).value
    med_eq = eq.spacing.median_nearest_spacing
    return SpacingComparison(
        n_robots=n, simulated_pair_distances=d_sim, equilibrium_pair_distances=d_eq,
        simulated_median_nearest=s_sim.median_nearest_spacing, equilibrium_median_nearest=med_eq,
        simulated_min_spacing=s_sim.min_spacing, equilibrium_min_spacing=eq.spacing.min_spacing,
        max_pair_distance_error=float(np.max(np.abs(d_sim - d_eq))) if d_sim.size else 0.0,
        median_relative_error=abs(s_sim.median_nearest_spacing - med_eq) / med_eq
        if n >= 2 and med_eq > 0 else 0.0,
        equilibrium_status=eq.status, simulation_status=sim.status, final_speed=speed,
        equilibrium_phi=eq.phi, simulated_phi=phi_sim)


def assert_spacing_matches_simulation(params: Params, *, n_robots: int | None = None,
                                      rtol: float = 0.05, atol: float = 1e-3,
                                      duration: float | None = None, seed: int | None = None,
                                      n_starts: int | None = None) -> SpacingComparison:
    """Raise AssertionError unless the simulated formation settles at the equilibrium spacing.

    For N <= 4 every sorted pair distance must agree within ``atol``; for N > 4 the median
    nearest-neighbour spacing within ``rtol`` (relative). The equilibrium must have converged
    and the simulation must not have diverged.

    Parameters
    ----------
    params : Params
        A whole parameter set with ``reference.type = "static"``.
    n_robots, duration, seed, n_starts : optional
        As in :func:`compare_spacing_with_simulation`.
    rtol : float
        Relative tolerance on the median nearest spacing (N > 4).
    atol : float
        Absolute tolerance on each sorted pair distance (N <= 4).

    Returns
    -------
    SpacingComparison
        The numbers compared.

    Raises
    ------
    AssertionError
        With :meth:`SpacingComparison.summary` in the message.
    ValueError
        ``reference.type`` is not ``"static"``.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> c = assert_spacing_matches_simulation(DEFAULT, n_robots=3, duration=20.0)
    >>> c.summary()                                      # doctest: +ELLIPSIS
    'N = 3: simulated median nearest spacing 0.466188, equilibrium 0.466188 ...'
    """
    c = compare_spacing_with_simulation(params, n_robots=n_robots, duration=duration, seed=seed,
                                        n_starts=n_starts)
    problems = []
    if c.equilibrium_status != eqm.CONVERGED:
        problems.append("the equilibrium solve did not converge")
    if c.simulation_status != "ok":
        problems.append(f"the simulation ended with status {c.simulation_status!r}")
    if c.n_robots <= 4:
        if c.max_pair_distance_error > atol:
            problems.append(f"pair distances differ by {c.max_pair_distance_error:.3g} > atol = {atol:g}")
    elif c.median_relative_error > rtol:
        problems.append(f"median nearest spacing differs by {c.median_relative_error:.3g} "
                        f"> rtol = {rtol:g}")
    if problems:
        raise AssertionError("; ".join(problems) + ". " + c.summary())
    return c
