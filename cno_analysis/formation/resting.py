"""The rest formation ``check`` judges: the equilibrium of ``formation.n_robots`` robots under
(eq. 10) with the fixed reference ``reference.position``, the resting formations its search met,
and the spectrum one Newton step on (the ``formation`` section of ``check`` judges it:
:mod:`cno_analysis.check.formation_section`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..params import Params, require_params
from . import equilibrium as eqm
from . import spectrum as spm
from .budget import Budget

__all__ = ["RestingFormation", "resting_formation", "newton_step_spectrum"]


@dataclass(frozen=True)
class RestingFormation:
    """The equilibrium of one parameter set and what its search found.

    Attributes
    ----------
    eq : Equilibrium
        The lowest stable rest formation (:func:`~.equilibrium.solve_equilibrium`).
    required_spacing : float
        2 ``robot_radius``.
    found : tuple of float
        Minimum spacings of the converged starts that are no saddle.
    worst_found : float
        The smallest of them (the equilibrium's own when none).
    resting : tuple of dict
        Distinct minima that are no saddle.
    lowest, tightest : dict or None
        The resting (else any) minimum of lowest Phi_c, of smallest spacing.
    newton_spectrum, newton_step : Spectrum or None, float or None
        Spectrum one projected Newton step on and that step's length; ``None`` when no re-check
        applies (unconverged, on the cut-off, a negative or zero eigenvalue, or Lanczos size).
    """

    eq: eqm.Equilibrium
    required_spacing: float
    found: tuple
    worst_found: float
    resting: tuple
    lowest: dict | None
    tightest: dict | None
    newton_spectrum: object
    newton_step: float | None


def newton_step_spectrum(eq: eqm.Equilibrium, pot, alpha1, reference):
    """Spectrum of Phi's Hessian one (projected) Newton step from ``eq.positions``, and the
    step's length: where the equilibrium would be if the solve had gone on."""
    import numpy as np

    P = eq.positions
    n = P.shape[0]
    if 2 * n > spm.DENSE_SPECTRUM_MAX:
        return None, None
    t = eqm.phi_terms(P, pot, alpha1, reference, sparse=False)
    H = t.hessian.toarray() if hasattr(t.hessian, "toarray") else np.asarray(t.hessian)
    Q = eqm.symmetry_modes(P, alpha1, reference)
    Pr = np.eye(2 * n) - Q @ Q.T
    # the symmetry modes are lifted to a large eigenvalue, so the step has no component on them
    M = Pr @ H @ Pr + (Q @ Q.T) * (1.0 + np.abs(H).sum(axis=1).max())
    step = -np.linalg.solve(M, Pr @ t.gradient)
    moved = P + step.reshape(n, 2)
    return eqm.hessian_spectrum(moved, pot, alpha1, reference), float(np.linalg.norm(step))


def _needs_newton_check(eq: eqm.Equilibrium) -> bool:
    """A converged interior equilibrium whose spectrum has no negative and no zero eigenvalue."""
    spec = eq.spectrum
    return (eq.success and eq.kind != "on-cutoff" and spec is not None and not spec.negative
            and not spec.zero)


def resting_formation(params: Params, eq: eqm.Equilibrium | None = None,
                      budget_s: float = math.inf) -> RestingFormation:
    """Solve (or take) the equilibrium of ``params`` and gather its resting formations.

    Parameters
    ----------
    params : Params
        A whole parameter set (``potential``, ``formation``, ``reference``, ``scenario.seed``).
    eq : Equilibrium, optional
        The equilibrium when the caller has solved it already.
    budget_s : float
        CPU seconds of the solve when ``eq`` is not given (:class:`~.budget.Budget`).

    Returns
    -------
    RestingFormation
        Frozen.

    Raises
    ------
    ParameterError
        ``params`` is not a whole :class:`~cno_analysis.params.Params`.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> r = resting_formation(DEFAULT.replace(formation={"n_robots": 3}))
    >>> r.eq.success, r.worst_found >= r.required_spacing
    (True, True)
    """
    params = require_params(params)
    f = params.formation
    pot = params.potential
    reference = tuple(params.reference.position)
    if eq is None:
        eq = eqm.solve_equilibrium(pot, f.n_robots, f.alpha1, reference, seed=params.scenario.seed,
                                   budget=Budget(budget_s, "formation"))
    # every converged descent is a formation the swarm can settle in, not only the lowest
    found = tuple(r["min_spacing"] for r in eq.starts
                  if r.get("status") == eqm.CONVERGED and r.get("min_spacing") is not None
                  and not r.get("negative_eigenvalues")   # a saddle is no resting formation
                  and r.get("stability") != "saddle")
    resting = tuple(m for m in eq.minima if m["stability"] != "saddle")
    lowest = min(resting or eq.minima, key=lambda m: m["phi_continuous"], default=None)
    tightest = min(resting or eq.minima, key=lambda m: m["min_spacing"], default=None)
    after, length = (newton_step_spectrum(eq, pot, f.alpha1, reference)
                     if _needs_newton_check(eq) else (None, None))
    return RestingFormation(eq, 2.0 * f.robot_radius, found,
                            min(found, default=eq.spacing.min_spacing), resting, lowest,
                            tightest, after, length)
