"""The simulation loop: N unicycles (eq. 3) under the tracking law (eq. 4) toward P_d (eq. 10).

:func:`simulate` integrates the closed loop with classical fixed-step RK4 (or, for small runs,
scipy's ``solve_ivp`` as a second integrator), records the trajectory and returns a
:class:`SimulationResult`. The per-step glue lives here (reference evaluation, obstacle
switches, divergence checks, metrics, recording, the progress line, the timing split); the
right-hand side, with its neighbour search, is one of the backends of
:mod:`cno_analysis.simulate.backends`.
"""

from __future__ import annotations

import array
import contextlib
import gc
import math
import os
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import InputError, ParameterError, SimulationError
from ..params import Params, hold_steps, require_params
from ..progress import Progress, from_legacy_flag
from . import tolerances as tol
from .backends import CasadiBackend, CompiledBackend, make_par
from .metrics import Metrics
from .neighbours import check_all_pairs_size
from .obstacles import EncounterState
from .progress import ProgressBar
from .references import checked, from_params

__all__ = ["simulate", "SimulationResult", "OK", "DIVERGED", "initial_state", "default_threads"]

#: Swarm size from which the compiled backend uses two threads by default.
PARALLEL_FROM_N = 4096


def runnable_processes() -> int | None:
    """Processes (threads) runnable on this machine right now, this one included
    (``procs_running`` of /proc/stat); None where the system does not say."""
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("procs_running "):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def default_threads(n: int) -> int:
    """The compiled backend's default thread count for ``n`` robots: 1 below
    :data:`PARALLEL_FROM_N`; else 2 (or the core count if smaller), unless every other core is
    busy right now (another runnable process per spare core): then a second thread would only
    wait for its turn (measured on 2 cores with one busy: 2 threads 1.2-1.6x slower than 1).
    The result does not depend on it (bitwise)."""
    cores = os.cpu_count() or 1
    if n < PARALLEL_FROM_N or cores < 2:
        return 1
    # the fewest of three looks a millisecond apart: a short-lived process (a shell command, a
    # kernel worker) does not make a machine busy
    samples = []
    for k in range(3):
        if k:
            time.sleep(1e-3)
        samples.append(runnable_processes())
    if None not in samples and min(samples) - 1 >= cores - 1:
        return 1
    return 2


OK = "ok"
DIVERGED = "diverged"
BACKENDS = {"compiled": CompiledBackend, "casadi": CasadiBackend}
INTEGRATORS = ("rk4", "solve_ivp")


@dataclass
class SimulationResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Times of the recorded frames (every ``record_every``-th step, and the last state).
    state : ndarray, shape (T, N, 3)
        x, y, phi of each robot (phi is not wrapped).
    desired : ndarray, shape (T, N, 2)
        P_d of (eq. 10) at each frame.
    reference : ndarray, shape (T, 2)
        The reference P_r(t) (the leader's target in leader mode).
    summary : dict
        Exactly the keys of summary.json (docs/interface.md s. 3).
    status : str
        ``"ok"`` or ``"diverged"``.
    message : str
        What happened; for a diverged run, the step, time and robot.
    sample_t, min_distance_t : ndarray, shape (S,)
        Every sample (step start and final state) and its smallest pair distance.
    mean_nearest_t : ndarray, shape (T,)
        Mean nearest-neighbour distance at each frame (over robots with a neighbour within the
        interaction radius).
    failed_step, failed_robot : int
        Where a diverged run stopped (-1 otherwise).
    warnings : list of str
        A duration that is not a whole number of steps; :func:`cno_analysis.scenario.step_stability.attach`
        adds ``scenario.dt`` beyond RK4's stability limits at the final configuration. The CLI
        prints them on stderr.
    neighbour_builds : int
        Neighbour-search builds (one per evaluation of the right-hand side).
    final_reference : ndarray, shape (4,)
        P_r and dP_r/dt at the last sample (for the step-size diagnostic).
    """

    t: np.ndarray
    state: np.ndarray
    desired: np.ndarray
    reference: np.ndarray
    summary: dict
    status: str
    message: str
    params: object = None
    sample_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    min_distance_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mean_nearest_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    failed_step: int = -1
    failed_robot: int = -1
    backend: str = "compiled"
    integrator: str = "rk4"
    neighbour_builds: int = 0
    encounters: int = 0
    warnings: list = field(default_factory=list)
    final_reference: np.ndarray = field(default_factory=lambda: np.zeros(4))

    @property
    def success(self) -> bool:
        return self.status == OK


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


#: Objects the young generations of Python's cyclic collector may hold during the loop before it
#: runs them (see :func:`_young_collections_only`); gc's own first threshold.
GC_YOUNG_OBJECTS = 700


@contextlib.contextmanager
def _young_collections_only():
    """A run without the cyclic collector's full passes: automatic collection off, and
    :func:`young_collection` (after every step, and here at the end) runs the two young
    generations instead. A full pass visits every object of the interpreter (45 000 after the
    imports: 16-22 ms, against 0.5 s for a whole fig5 run at N = 1e4) and a run makes no
    reference cycles, so a full pass inside it finds nothing to free: it is deferred to after
    the run, not avoided (``timeit`` disables the collector for the same reason). Cyclic
    garbage a reference callable might make is still collected while young. The collector's
    state is restored."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        young_collection()
        if enabled:
            gc.enable()


def young_collection() -> None:
    """Collect generations 0 and 1 once generation 0 holds :data:`GC_YOUNG_OBJECTS`."""
    if gc.get_count()[0] > GC_YOUNG_OBJECTS:
        gc.collect(1)


def _pack(ref: Callable, t: float) -> np.ndarray:
    p, v = ref(t)
    return np.concatenate([p, v])


class _Recorder:
    """Frames every ``stride`` steps plus the last; per-sample distances."""

    def __init__(self, n: int, steps: int, stride: int, inverse=None):
        self.stride = stride
        self.inverse = inverse
        frames = len(range(0, steps, stride)) + 1
        self.t = np.zeros(frames)
        # filled now: the pages are faulted in here in one sequential pass, not by the
        # gathers of every frame (measured: 5 ms here against 14 ms there, fig5 N = 1e4)
        self.state = np.empty((frames, n, 3))
        self.state.fill(0.0)
        self.desired = np.empty((frames, n, 2))
        self.desired.fill(0.0)
        self.reference = np.zeros((frames, 2))
        self.mean_nearest = np.zeros(frames)
        self.count = 0
        # 8 bytes a sample (a list of Python floats took ~32): runs may have 1e8 steps
        self.sample_t = array.array("d")
        self.min_dist = array.array("d")
        self.last_frame_k = -1

    def sample(self, k, t, q, Pd, ref4, smallest, near2, radius, final=False):
        self.sample_t.append(float(t))
        self.min_dist.append(float(smallest))
        if final or k % self.stride == 0:
            self.frame(k, t, q, Pd, ref4, near2, radius)

    def frame(self, k, t, q, Pd, ref4, near2, radius):
        """Record a frame (without a sample); once per step k."""
        if self.last_frame_k == k:
            return
        self.last_frame_k = k
        i = self.count
        self.t[i] = t
        if self.inverse is None:
            self.state[i] = q
            self.desired[i] = Pd
        else:   # straight into the frame, without a temporary
            np.take(q, self.inverse, axis=0, out=self.state[i])
            np.take(Pd, self.inverse, axis=0, out=self.desired[i])
        self.reference[i] = ref4[:2]
        near = np.sqrt(near2)
        near = near[near < radius]
        self.mean_nearest[i] = float(np.mean(near)) if near.size else np.nan
        self.count += 1

    def arrays(self):
        c = self.count
        if c == len(self.t):   # every frame filled (a run that ended): no copy needed
            return self.t, self.state, self.desired, self.reference, self.mean_nearest
        return (self.t[:c].copy(), self.state[:c].copy(), self.desired[:c].copy(),
                self.reference[:c].copy(), self.mean_nearest[:c].copy())


def _part1by1(x: np.ndarray) -> np.ndarray:
    x = x.astype(np.uint64) & np.uint64(0xFFFF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x00FF00FF)
    x = (x | (x << np.uint64(4))) & np.uint64(0x0F0F0F0F)
    x = (x | (x << np.uint64(2))) & np.uint64(0x33333333)
    x = (x | (x << np.uint64(1))) & np.uint64(0x55555555)
    return x


def spatial_order(P: np.ndarray, cell: float, keep_first: bool) -> np.ndarray:
    """A permutation putting robots that are close in the plane close in memory (Morton order
    of cells of size ``cell``), so the pair loops touch nearby memory; robot 0 stays first when
    ``keep_first`` (the leader)."""
    lo = P.min(axis=0)
    span = max(float(np.max(P.max(axis=0) - lo)), 1e-300)
    size = cell if math.isfinite(cell) and cell > 0 else span
    size = max(size, span / 65535.0)
    c = np.floor((P - lo) / size).astype(np.int64)
    key = _part1by1(c[:, 0]) | (_part1by1(c[:, 1]) << np.uint64(1))
    order = np.argsort(key, kind="stable")
    if keep_first:
        order = np.concatenate([[0], order[order != 0]])
    return order


def _bad_robot(q: np.ndarray) -> int:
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
        :func:`default_threads` (2 from :data:`PARALLEL_FROM_N` robots on unless the other
        core is busy, 1 below). The result does not depend on it.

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
    with _young_collections_only():
        return _simulate(params, reference=reference, progress=progress, backend=backend,
                         integrator=integrator, record_every=record_every, threads=threads)


def _simulate(params, *, reference, progress, backend, integrator, record_every, threads):
    """:func:`simulate`'s run, under :func:`_young_collections_only`."""
    params = require_params(params)
    progress = from_legacy_flag(progress, "simulate")
    if backend not in BACKENDS:
        raise InputError(f"`backend` must be one of {tuple(BACKENDS)}, got {backend!r}")
    if integrator not in INTEGRATORS:
        raise InputError(f"`integrator` must be one of {INTEGRATORS}, got {integrator!r}")
    wall0 = time.perf_counter()
    sc, tr = params.scenario, params.tracking
    ref = checked(reference) if reference is not None else from_params(params.reference)
    seeds = np.random.SeedSequence(sc.seed).spawn(2)
    n_given = (len(sc.initial_state) if sc.initial_state is not None
               else params.formation.n_robots)
    check_all_pairs_size(n_given, params.potential.sensing_distance)  # before drawing a start
    q = initial_state(params, np.random.default_rng(seeds[0]))
    n = q.shape[0]
    radius = max(params.potential.sensing_distance, 2.0 * params.formation.robot_radius)
    # Large swarms run internally in a spatial (Morton) order for memory locality; frames and
    # indices are mapped back, so the caller never sees it (the sums' order, hence round-off,
    # and the order of the obstacle-angle draws, differ from the unsorted run).
    order = inverse = None
    if n >= tol.REORDER_MIN_N and integrator == "rk4":
        order = spatial_order(q[:, :2], radius, params.leader.enabled)
        inverse = np.argsort(order)
        q = q[order]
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

    if threads is None:
        # Results are bitwise identical for any thread count (docs/simulator.md), so large swarms
        # use both cores by default (benchmarks/bench_simulate.py --threads 1 / 2).
        env = os.environ.get("CNO_ANALYSIS_THREADS")
        try:
            threads = default_threads(n) if env is None else int(env)
        except ValueError:
            raise InputError(f"$CNO_ANALYSIS_THREADS must be an integer >= 1, got {env!r}") \
                from None
    if not (isinstance(threads, int) and threads >= 1):
        raise InputError(f"`threads` must be an integer >= 1, got {threads!r}")
    check_all_pairs_size(n, params.potential.sensing_distance)
    collide = 2.0 * params.formation.robot_radius
    impl = BACKENDS[backend](make_par(params), n, threads, cell=radius, collide=collide)
    enc = EncounterState(n, params.obstacles, params.obstacle_avoidance,
                         np.random.default_rng(seeds[1]))
    metrics = Metrics(n, params.formation.robot_radius, params.obstacles, radius)
    rec = _Recorder(n, steps, record_every, inverse)
    bar = ProgressBar(steps, n, progress)
    status, message, failed_step, failed_robot = OK, "", -1, -1

    def sample(k, t, q, out, Pd, near2, ref4, final=False):
        smallest = metrics.observe(t, q, out[:, 2], near2, impl.collisions())
        rec.sample(k, t, q, Pd, ref4, smallest, near2, radius, final=final)

    k_done = 0
    t_setup = time.perf_counter() - wall0
    with bar:  # the progress line is closed before any error propagates
        bar.update(0)
        if integrator == "solve_ivp":
            q, k_done = _run_solve_ivp(impl, q, ref, dt, steps, enc, sample)
            if k_done < steps:
                status = DIVERGED
                failed_step, failed_robot = k_done, max(0, _bad_robot(q))
                message = f"solve_ivp stopped at step {k_done}"
            bar.update(k_done)
        else:
            vw = Pd_hold = None
            for k in range(steps):
                t = k * dt
                enc.update(q[:, :2])
                if hold == 0:
                    ref3 = np.array([_pack(ref, t), _pack(ref, t + 0.5 * dt),
                                     _pack(ref, t + dt)])
                    q1, out, Pd, near2 = impl.rk4(q, dt, ref3, enc.s_o, enc.rot)
                    ref4 = ref3[0]
                else:
                    ref4 = _pack(ref, t)
                    _qd, out_c, Pd_c, near2 = impl.rhs(q, ref4, enc.s_o, enc.rot)
                    if k % hold == 0:
                        vw = np.ascontiguousarray(out_c[:, :2])
                        Pd_hold = Pd_c.copy()
                    out = np.zeros((n, 4))
                    out[:, 2] = np.hypot(*(Pd_hold - q[:, :2]).T)
                    Pd = Pd_hold
                    q1 = impl.hold_rk4(q, dt, vw)
                sample(k, t, q, out, Pd, near2, ref4)
                bad = _bad_robot(q1)
                if bad >= 0:
                    robot = int(order[bad]) if order is not None else bad
                    status, failed_step, failed_robot = DIVERGED, k + 1, robot
                    message = (f"diverged: the state of robot {robot} became "
                               f"{'non-finite' if not np.isfinite(q1[bad]).all() else 'unbounded'}"
                               f" at step {k + 1} (t = {(k + 1) * dt:g}); kept the states up "
                               f"to step {k} (t = {k * dt:g})")
                    break
                q = q1
                k_done = k + 1
                bar.update(k_done)
                young_collection()
    t_stepping = time.perf_counter() - wall0 - t_setup
    t_end = k_done * dt
    near2_final = None
    if status == DIVERGED and integrator == "rk4":
        # the last good state (step k_done) was sampled in the loop: its frame, once
        rec.frame(k_done, t_end, q, Pd, ref4, near2, radius)
        near2_final = near2[inverse] if inverse is not None else near2
    elif status == OK or integrator == "rk4":
        # Final sample at the last good state.
        enc.update(q[:, :2])
        ref4 = _pack(ref, t_end)
        _qd, out, Pd, near2 = impl.rhs(q, ref4, enc.s_o, enc.rot)
        if hold:
            out = out.copy()
            out[:, 2] = np.hypot(*(Pd_hold - q[:, :2]).T) if Pd_hold is not None else out[:, 2]
            Pd = Pd_hold if Pd_hold is not None else Pd
        sample(k_done, t_end, q, out, Pd, near2, ref4, final=True)
        near2_final = near2[inverse] if inverse is not None else near2
    if status == OK:
        message = f"completed {k_done} steps of dt = {dt:g} ({n} robots)"
    t_arr, state, desired, reference_arr, mean_near = rec.arrays()
    warnings = []
    if abs(steps * dt - sc.duration) > 1e-9 * sc.duration:
        warnings.append(f"scenario.duration = {sc.duration:g} is not a whole number of steps of "
                        f"dt = {dt:g}: the run has {steps} steps and ends at t = {steps * dt:g}")
    q_final = q[inverse] if inverse is not None else q
    summary = metrics.summary(n, t_end, k_done, q_final, near2_final)
    t_output = time.perf_counter() - wall0 - t_setup - t_stepping
    summary.update(timings(t_setup, t_stepping, t_output))
    return SimulationResult(
        t=t_arr, state=state, desired=desired, reference=reference_arr, summary=summary,
        status=status, message=message, params=params, sample_t=np.array(rec.sample_t, dtype=float),
        min_distance_t=np.array(rec.min_dist, dtype=float), mean_nearest_t=mean_near,
        failed_step=failed_step, failed_robot=failed_robot, backend=backend,
        integrator=integrator, neighbour_builds=impl.builds, encounters=enc.encounters,
        warnings=warnings, final_reference=_pack(ref, t_end))


def timings(setup: float, stepping: float, output: float) -> dict:
    """The summary.json timing keys: ``wall_time_s`` is the sum of the three parts."""
    return {"wall_time_s": float(setup + stepping + output), "setup_time_s": float(setup),
            "stepping_time_s": float(stepping), "output_time_s": float(output)}


def add_output_time(summary: dict, seconds: float) -> None:
    """Charge ``seconds`` of work after the run (writing files, diagnostics) to
    ``output_time_s`` and to the total ``wall_time_s``."""
    summary["output_time_s"] = float(summary.get("output_time_s", 0.0) + seconds)
    summary["wall_time_s"] = float(summary.get("wall_time_s", 0.0) + seconds)


def _run_solve_ivp(impl, q0, ref, dt, steps, enc, sample):
    """Second integrator: solve_ivp over the whole run, sampled at the RK4 step times."""
    from scipy.integrate import solve_ivp

    n = q0.shape[0]

    def fun(t, y):
        return impl.rhs(y.reshape(n, 3), _pack(ref, t), enc.s_o, enc.rot)[0].ravel()

    t_eval = np.arange(steps + 1) * dt
    sol = solve_ivp(fun, (0.0, steps * dt), q0.ravel(), method=tol.SOLVE_IVP_METHOD,
                    rtol=tol.SOLVE_IVP_RTOL, atol=tol.SOLVE_IVP_ATOL, t_eval=t_eval)
    done = sol.y.shape[1] - 1
    for k in range(done):
        qk = sol.y[:, k].reshape(n, 3)
        ref4 = _pack(ref, t_eval[k])
        _qd, out, Pd, near2 = impl.rhs(qk, ref4, enc.s_o, enc.rot)
        sample(k, t_eval[k], qk, out, Pd, near2, ref4)
    return sol.y[:, done].reshape(n, 3).copy(), done
