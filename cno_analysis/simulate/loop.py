"""The simulation loop: N unicycles (eq. 3) under the tracking law (eq. 4) toward P_d (eq. 10).

:func:`simulate` integrates the closed loop with classical fixed-step RK4 (or, for small runs,
scipy's ``solve_ivp`` as a second integrator, :mod:`.ivp`), records the trajectory
(:mod:`.frames`) and returns a :class:`~.result.SimulationResult`. The per-step glue lives here
(reference evaluation, obstacle switches, divergence checks, metrics, the progress line, the
timing split); the right-hand side, with its neighbour search, is one of the backends of
:mod:`cno_analysis.simulate.backends`; the start is :mod:`.initial`, the memory order
:mod:`.ordering`, the thread count and the collector :mod:`.host`.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import InputError
from ..params import Params, hold_steps, require_params
from ..progress import Progress, from_legacy_flag
from . import host
from . import tolerances as tol
from .backends import CasadiBackend, CompiledBackend, make_par
from .frames import Recorder
from .initial import initial_state
from .ivp import run_solve_ivp
from .metrics import Metrics
from .neighbours import check_all_pairs_size
from .obstacles import EncounterState
from .ordering import spatial_order
from .progress import ProgressBar
from .references import checked, from_params, pack
from .result import DIVERGED, OK, SimulationResult, timings

__all__ = ["simulate", "bad_robot", "BACKENDS", "INTEGRATORS"]

BACKENDS = {"compiled": CompiledBackend, "casadi": CasadiBackend}
INTEGRATORS = ("rk4", "solve_ivp")


def simulate(params: Params, *,
             reference: Callable[[float], tuple[np.ndarray, np.ndarray]] | None = None,
             progress: Progress | None = None, backend: str = "compiled",
             integrator: str = "rk4", record_every: int | None = None,
             threads: int | None = None) -> SimulationResult:
    """Simulate the swarm of a scenario (docs/interface.md s. 3).

    Each robot follows the unicycle kinematics (eq. 3) under the tracking law (eq. 4) toward its
    desired point P_d (eq. 10): the reference P_r(t), the formation force F_i (eq. 7) summed over
    neighbours closer than ``sensing_distance``, and the obstacle term s_oi alpha2 P_oi
    (eq. 8, 9, 11). With ``tracking.feedforward = "exact"`` the heading rate of the target
    d(phi_d)/dt uses dP_d/dt = dP_r/dt + alpha1 dF_i/dt (+ the obstacle term's rate), with
    dF_i/dt = sum_j J(P_i - P_j)(Pdot_i - Pdot_j) from the pair-force Jacobian.

    Parameters
    ----------
    params : Params
        A scenario (:func:`cno_analysis.params.load`).
    reference : callable, optional
        ``t -> (P_r (2,), P_r_dot (2,))``, overriding ``params.reference``.
    progress : callable, optional
        Receives the progress line (bar, steps, elapsed time, rate, ETA) as
        :class:`cno_analysis.progress.Update` messages, a few per second; ``None`` (default) is
        silent. :class:`cno_analysis.progress.TerminalLines` draws it on stderr. The ``bool``
        flag of earlier versions still works, with a ``DeprecationWarning``.
    backend : {"compiled", "casadi"}
        ``"compiled"``: C code generated from the CasADi model (needs a C compiler);
        ``"casadi"``: the same Functions evaluated by CasADi (slow, no compiler).
    integrator : {"rk4", "solve_ivp"}
        Fixed-step classical RK4 at ``scenario.dt``; or scipy's ``solve_ivp`` (DOP853, tight
        tolerances), sampled at the same times, for small runs without obstacles and with
        continuous control (the tests' second integrator).
    record_every : int, optional
        Record every k-th step (the metrics still see every step). Default 1, raised
        automatically when the frames would exceed ``tolerances.RECORD_BUDGET_BYTES``.
    threads : int, optional
        OpenMP threads of the compiled backend; default ``$CNO_ANALYSIS_THREADS``, else
        :func:`.host.default_threads` (2 from :data:`.host.PARALLEL_FROM_N` robots on unless
        the other core is busy, 1 below). The result does not depend on it.

    Returns
    -------
    SimulationResult
        ``summary["step_stability"]`` is None (the diagnostic runs the analyses' code: see
        :func:`cno_analysis.scenario.step_stability.attach`). ``status`` is ``"diverged"`` when the
        state became non-finite or left
        ``|x|, |y| <= DIVERGENCE_BOUND``; the frames up to the last good state are kept and the
        message names the step and the robot.

    Raises
    ------
    InputError
        Unknown ``backend`` or ``integrator``, an unusable ``reference`` callable, or a
        ``solve_ivp`` run with obstacles or sampled control.
    ParameterError
        ``params`` not a whole :class:`~cno_analysis.params.Params`;
        ``tracking.sample_period`` not a multiple of ``scenario.dt``; all-pairs interaction
        (``sensing_distance = inf``) for too many robots.
    SimulationError
        No C compiler for the compiled backend, or a kernel error.
    TypeError
        ``progress`` is neither callable nor ``None``.

    Examples
    --------
    >>> from cno_analysis.params import DEFAULT
    >>> r = simulate(DEFAULT.replace(scenario={"duration": 0.1}))
    >>> r.status, r.state.shape
    ('ok', (11, 20, 3))
    >>> lines = []
    >>> r = simulate(DEFAULT.replace(scenario={"duration": 0.1}), progress=lines.append)
    >>> lines[-1]                                    # doctest: +ELLIPSIS
    'simulate [##############################] 100.0% (10/10 steps) ...done'
    """
    with host.young_collections_only():
        return _simulate(params, reference=reference, progress=progress, backend=backend,
                         integrator=integrator, record_every=record_every, threads=threads)


@dataclass
class _Run:
    """One run: what :func:`_setup` made, and the loop's state (the last sample's values, the
    held control of sampled runs, how far the run got and how it ended)."""

    params: Params
    ref: Callable
    q: np.ndarray
    order: np.ndarray | None
    inverse: np.ndarray | None
    radius: float
    dt: float
    steps: int
    hold: int
    impl: object
    enc: EncounterState
    metrics: Metrics
    rec: Recorder
    bar: ProgressBar
    status: str = OK
    message: str = ""
    failed_step: int = -1
    failed_robot: int = -1
    k_done: int = 0
    vw: np.ndarray | None = None
    Pd_hold: np.ndarray | None = None
    Pd: np.ndarray | None = None
    ref4: np.ndarray | None = None
    near2: np.ndarray | None = None

    def sample(self, k, t, q, out, Pd, near2, ref4, final=False):
        """Feed one sample (step start or final state) to the metrics and the recorder."""
        smallest = self.metrics.observe(t, q, out[:, 2], near2, self.impl.collisions())
        self.rec.sample(k, t, q, Pd, ref4, smallest, near2, self.radius, final=final)


def _simulate(params, *, reference, progress, backend, integrator, record_every, threads):
    """:func:`simulate`'s run, under :func:`.host.young_collections_only`."""
    params = require_params(params)
    progress = from_legacy_flag(progress, "simulate")
    if backend not in BACKENDS:
        raise InputError(f"`backend` must be one of {tuple(BACKENDS)}, got {backend!r}")
    if integrator not in INTEGRATORS:
        raise InputError(f"`integrator` must be one of {INTEGRATORS}, got {integrator!r}")
    wall0 = time.perf_counter()
    run = _setup(params, reference, progress, backend, integrator, record_every, threads)
    t_setup = time.perf_counter() - wall0
    with run.bar:  # the progress line is closed before any error propagates
        run.bar.update(0)
        if integrator == "solve_ivp":
            _integrate_solve_ivp(run)
        else:
            _integrate_rk4(run)
    t_stepping = time.perf_counter() - wall0 - t_setup
    near2_final = _final_sample(run, integrator)
    return _result(run, backend, integrator, wall0, t_setup, t_stepping, near2_final)


def _start(params, reference, integrator):
    """The reference, the start (in Morton order for large RK4 swarms), the interaction radius
    and the obstacle draws' generator, in the order the seeds are spent."""
    sc = params.scenario
    ref = checked(reference) if reference is not None else from_params(params.reference)
    seeds = np.random.SeedSequence(sc.seed).spawn(2)
    n_given = (len(sc.initial_state) if sc.initial_state is not None
               else params.formation.n_robots)
    check_all_pairs_size(n_given, params.potential.sensing_distance)  # before drawing a start
    q = initial_state(params, np.random.default_rng(seeds[0]))
    radius = max(params.potential.sensing_distance, 2.0 * params.formation.robot_radius)
    # memory locality; frames and indices are mapped back (round-off and draw order differ)
    order = inverse = None
    if q.shape[0] >= tol.REORDER_MIN_N and integrator == "rk4":
        order = spatial_order(q[:, :2], radius, params.leader.enabled)
        inverse = np.argsort(order)
        q = q[order]
    return ref, q, order, inverse, radius, np.random.default_rng(seeds[1])


def _thread_count(threads, n: int) -> int:
    """``threads``, else ``$CNO_ANALYSIS_THREADS``, else :func:`.host.default_threads`."""
    if threads is None:
        # bitwise identical for any count (docs/simulator.md), so large swarms use both cores
        env = os.environ.get("CNO_ANALYSIS_THREADS")
        try:
            threads = host.default_threads(n) if env is None else int(env)
        except ValueError:
            raise InputError(f"$CNO_ANALYSIS_THREADS must be an integer >= 1, got {env!r}") \
                from None
    if not (isinstance(threads, int) and threads >= 1):
        raise InputError(f"`threads` must be an integer >= 1, got {threads!r}")
    return threads


def _setup(params, reference, progress, backend, integrator, record_every, threads) -> _Run:
    """Check the run's options and build its start, backend, obstacles, metrics, recorder and
    progress line."""
    sc = params.scenario
    ref, q, order, inverse, radius, obstacle_rng = _start(params, reference, integrator)
    n = q.shape[0]
    dt = float(sc.dt)
    steps = max(1, int(round(sc.duration / dt)))
    hold = hold_steps(params)
    if integrator == "solve_ivp" and (params.obstacles or hold):
        raise InputError("integrator \"solve_ivp\" supports runs without obstacles and with "
                         "continuous control (tracking.sample_period = 0)")
    if record_every is None:
        per_step = n * 5 * 8
        record_every = max(1, math.ceil((steps + 1) * per_step / tol.RECORD_BUDGET_BYTES))
    elif not (isinstance(record_every, int) and record_every >= 1):
        raise InputError(f"`record_every` must be an integer >= 1, got {record_every!r}")
    threads = _thread_count(threads, n)
    check_all_pairs_size(n, params.potential.sensing_distance)
    collide = 2.0 * params.formation.robot_radius
    impl = BACKENDS[backend](make_par(params), n, threads, cell=radius, collide=collide)
    enc = EncounterState(n, params.obstacles, params.obstacle_avoidance, obstacle_rng)
    metrics = Metrics(n, params.formation.robot_radius, params.obstacles, radius)
    rec = Recorder(n, steps, record_every, inverse)
    bar = ProgressBar(steps, n, progress)
    return _Run(params, ref, q, order, inverse, radius, dt, steps, hold, impl, enc, metrics,
                rec, bar)


def _integrate_solve_ivp(run: _Run) -> None:
    """The whole run by :func:`.ivp.run_solve_ivp`; a run it cannot finish is diverged."""
    run.q, run.k_done = run_solve_ivp(run.impl, run.q, run.ref, run.dt, run.steps, run.enc,
                                      run.sample)
    if run.k_done < run.steps:
        run.status = DIVERGED
        run.failed_step, run.failed_robot = run.k_done, max(0, bad_robot(run.q))
        run.message = f"solve_ivp stopped at step {run.k_done}"
    run.bar.update(run.k_done)


def _rk4_step(run: _Run, q, k: int, t: float):
    """One RK4 step from ``q`` at step ``k``: continuous control (eq. 4) or, with
    ``tracking.sample_period``, the control held since its last sample; returns the next
    state and the sample of ``q`` (out, P_d of eq. 10, near2, the packed reference)."""
    impl, dt, ref, enc = run.impl, run.dt, run.ref, run.enc
    if run.hold == 0:
        ref3 = np.array([pack(ref, t), pack(ref, t + 0.5 * dt), pack(ref, t + dt)])
        q1, out, Pd, near2 = impl.rk4(q, dt, ref3, enc.s_o, enc.rot)
        return q1, out, Pd, near2, ref3[0]
    ref4 = pack(ref, t)
    _qd, out_c, Pd_c, near2 = impl.rhs(q, ref4, enc.s_o, enc.rot)
    if k % run.hold == 0:
        run.vw = np.ascontiguousarray(out_c[:, :2])
        run.Pd_hold = Pd_c.copy()
    out = np.zeros((q.shape[0], 4))
    out[:, 2] = np.hypot(*(run.Pd_hold - q[:, :2]).T)
    q1 = impl.hold_rk4(q, dt, run.vw)
    return q1, out, run.Pd_hold, near2, ref4


def _integrate_rk4(run: _Run) -> None:
    """The fixed-step RK4 loop: sample each step's start, stop at the first diverged state
    (keeping the last good one)."""
    q, dt = run.q, run.dt
    for k in range(run.steps):
        t = k * dt
        run.enc.update(q[:, :2])
        q1, out, Pd, near2, ref4 = _rk4_step(run, q, k, t)
        run.Pd, run.near2, run.ref4 = Pd, near2, ref4
        run.sample(k, t, q, out, Pd, near2, ref4)
        bad = bad_robot(q1)
        if bad >= 0:
            robot = int(run.order[bad]) if run.order is not None else bad
            run.status, run.failed_step, run.failed_robot = DIVERGED, k + 1, robot
            run.message = (f"diverged: the state of robot {robot} became "
                           f"{'non-finite' if not np.isfinite(q1[bad]).all() else 'unbounded'}"
                           f" at step {k + 1} (t = {(k + 1) * dt:g}); kept the states up "
                           f"to step {k} (t = {k * dt:g})")
            break
        q = q1
        run.k_done = k + 1
        run.bar.update(run.k_done)
        host.young_collection()
    run.q = q


def _final_sample(run: _Run, integrator: str):
    """Sample the last good state (a diverged RK4 run has: its frame only); return its squared
    nearest-neighbour distances in the caller's robot order."""
    t_end = run.k_done * run.dt
    q, inverse, enc = run.q, run.inverse, run.enc
    near2_final = None
    if run.status == DIVERGED and integrator == "rk4":
        # the last good state (step k_done) was sampled in the loop: its frame, once
        run.rec.frame(run.k_done, t_end, q, run.Pd, run.ref4, run.near2, run.radius)
        near2_final = run.near2[inverse] if inverse is not None else run.near2
    elif run.status == OK or integrator == "rk4":
        enc.update(q[:, :2])
        ref4 = pack(run.ref, t_end)
        _qd, out, Pd, near2 = run.impl.rhs(q, ref4, enc.s_o, enc.rot)
        if run.hold:
            Pd_hold = run.Pd_hold
            out = out.copy()
            out[:, 2] = np.hypot(*(Pd_hold - q[:, :2]).T) if Pd_hold is not None else out[:, 2]
            Pd = Pd_hold if Pd_hold is not None else Pd
        run.sample(run.k_done, t_end, q, out, Pd, near2, ref4, final=True)
        near2_final = near2[inverse] if inverse is not None else near2
    return near2_final


def _result(run: _Run, backend, integrator, wall0, t_setup, t_stepping,
            near2_final) -> SimulationResult:
    """The run's :class:`~.result.SimulationResult`: frames, summary, status and timings."""
    sc, dt, n, rec = run.params.scenario, run.dt, run.q.shape[0], run.rec
    t_end = run.k_done * dt
    if run.status == OK:
        run.message = f"completed {run.k_done} steps of dt = {dt:g} ({n} robots)"
    t_arr, state, desired, reference_arr, mean_near = rec.arrays()
    warnings = []
    if abs(run.steps * dt - sc.duration) > 1e-9 * sc.duration:
        warnings.append(f"scenario.duration = {sc.duration:g} is not a whole number of steps of "
                        f"dt = {dt:g}: the run has {run.steps} steps and ends at "
                        f"t = {run.steps * dt:g}")
    q_final = run.q[run.inverse] if run.inverse is not None else run.q
    summary = run.metrics.summary(n, t_end, run.k_done, q_final, near2_final)
    t_output = time.perf_counter() - wall0 - t_setup - t_stepping
    summary.update(timings(t_setup, t_stepping, t_output))
    return SimulationResult(
        t=t_arr, state=state, desired=desired, reference=reference_arr, summary=summary,
        status=run.status, message=run.message, params=run.params,
        sample_t=np.array(rec.sample_t, dtype=float),
        min_distance_t=np.array(rec.min_dist, dtype=float), mean_nearest_t=mean_near,
        failed_step=run.failed_step, failed_robot=run.failed_robot, backend=backend,
        integrator=integrator, neighbour_builds=run.impl.builds, encounters=run.enc.encounters,
        warnings=warnings, final_reference=pack(run.ref, t_end))


def bad_robot(q: np.ndarray) -> int:
    """Index of the first robot whose state is non-finite or beyond DIVERGENCE_BOUND, else -1."""
    # Fast path, two reductions over the contiguous array (NaN propagates through both and
    # fails the tests): every component, the headings too, within the bound, so nothing is bad.
    # Otherwise the exact test below (the headings need only be finite).
    if q.size == 0 or (np.max(q) <= tol.DIVERGENCE_BOUND
                       and np.min(q) >= -tol.DIVERGENCE_BOUND):
        return -1
    bad = ~np.isfinite(q).all(axis=1) | (np.abs(q[:, :2]) > tol.DIVERGENCE_BOUND).any(axis=1)
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else -1
