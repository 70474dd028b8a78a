"""Whole-run behaviour: determinism, divergence, obstacles, sampled control, saturation,
outputs, the example scenarios and the error messages."""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cno_analysis.errors import InputError, ParameterError, SimulationError
from cno_analysis.params import DEFAULT, load
from cno_analysis.progress import TerminalLines, Update
from cno_analysis.report import write_outputs
from cno_analysis.simulate import metrics, simulate
from cno_analysis.simulate import compiled
from cno_analysis.simulate import tolerances as tol
from cno_analysis.simulate.obstacles import distance

ROOT = Path(__file__).resolve().parents[1]
# sweep_*.toml are sweep SPECs (tests/test_sweep_hstability.py), not scenario files
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.toml") if not p.name.startswith("sweep_"))
SHORT = DEFAULT.replace(scenario={"duration": 1.0, "dt": 0.01})


def test_same_seed_same_run_other_seed_other_run():
    a = simulate(SHORT)
    b = simulate(SHORT)
    c = simulate(SHORT.replace(scenario={"seed": 1}))
    assert np.array_equal(a.state, b.state) and np.array_equal(a.desired, b.desired)
    assert not np.allclose(a.state[0], c.state[0])


def test_initial_state_follows_the_region_and_heading_rule():
    # radius 0.005: packing fraction 0.08, so some robots are redrawn (inside the region too)
    p = DEFAULT.replace(formation={"n_robots": 500, "robot_radius": 0.005},
                        scenario={"duration": 0.01, "initial_region": [1.0, 2.0, -3.0, -2.5]})
    q0 = simulate(p).state[0]
    assert np.all((q0[:, 0] >= 1.0) & (q0[:, 0] <= 2.0))
    assert np.all((q0[:, 1] >= -3.0) & (q0[:, 1] <= -2.5))
    assert np.all((q0[:, 2] > -math.pi) & (q0[:, 2] <= math.pi))


def _start(p):
    from cno_analysis.simulate.initial import initial_state
    return initial_state(p, np.random.default_rng(np.random.SeedSequence(p.scenario.seed).spawn(2)[0]))


@pytest.mark.parametrize("seed", range(6))
def test_random_start_redraws_overlapping_robots_and_keeps_the_rest(seed):
    """redraw_overlaps (default): no pair of the start closer than 2 robot_radius; the robots
    that did not overlap keep the literal draw's positions and every robot its heading; the
    literal draw (redraw_overlaps = false) is the independent uniform one."""
    from scipy.spatial.distance import pdist, squareform

    p = DEFAULT.replace(formation={"n_robots": 200, "robot_radius": 0.08},
                        scenario={"seed": seed, "initial_region": [-3.0, 3.0, -3.0, 3.0]})
    literal = _start(p.replace(scenario={"redraw_overlaps": False}))
    redrawn = _start(p)
    gap = 2 * p.formation.robot_radius
    assert pdist(literal[:, :2]).min() < gap  # the test needs overlaps (packing 0.11)
    assert pdist(redrawn[:, :2]).min() >= gap
    assert np.array_equal(literal[:, 2], redrawn[:, 2])
    d = squareform(pdist(literal[:, :2]))
    np.fill_diagonal(d, np.inf)
    lower = np.tril(d < gap)  # i overlaps a lower-numbered robot: i is redrawn
    kept = ~lower.any(axis=1)
    assert np.array_equal(literal[kept], redrawn[kept])
    assert not np.allclose(literal[~kept, :2], redrawn[~kept, :2])


def test_a_start_that_cannot_be_separated_is_a_parameter_error():
    p = DEFAULT.replace(formation={"n_robots": 400, "robot_radius": 0.1})  # packing 0.79
    with pytest.raises(ParameterError, match="scenario.initial_region.*packing fraction"):
        simulate(p)
    # the literal draw is still available
    assert simulate(p.replace(scenario={"redraw_overlaps": False, "duration": 0.01})
                    ).status == "ok"


def test_divergence_stops_with_step_and_robot_and_keeps_the_run():
    def ref(t):
        bad = math.nan if t > 0.305 else 0.0
        return np.array([bad, 0.0]), np.zeros(2)
    r = simulate(SHORT, reference=ref)
    assert r.status == "diverged" and not r.success
    assert r.failed_step == 31 and r.failed_robot == 0
    assert "step 31" in r.message and "robot 0" in r.message
    assert np.all(np.isfinite(r.state)) and r.t[-1] == pytest.approx(0.30)
    assert r.summary["steps"] == 30
    assert set(r.summary) == set(metrics.SUMMARY_KEYS)


def test_reference_callable_with_wrong_shape_is_an_input_error():
    with pytest.raises(InputError, match="reference"):
        simulate(SHORT, reference=lambda t: (np.zeros(3), np.zeros(2)))


@pytest.mark.parametrize("kwargs,match", [({"backend": "gpu"}, "backend"),
                                          ({"integrator": "euler"}, "integrator"),
                                          ({"record_every": 0}, "record_every"),
                                          ({"threads": 0}, "threads")])
def test_bad_options_are_input_errors(kwargs, match):
    with pytest.raises(InputError, match=match):
        simulate(SHORT, **kwargs)


def test_missing_compiler_is_a_clear_error(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(SimulationError, match="C compiler"):
        compiled.find_compiler()


def test_all_pairs_for_too_many_robots_is_refused():
    p = DEFAULT.replace(potential={"sensing_distance": math.inf}, formation={"n_robots": 4000},
                        scenario={"duration": 0.01})
    with pytest.raises(ParameterError, match="sensing_distance"):
        simulate(p)


def test_sample_period_must_be_a_multiple_of_dt():
    with pytest.raises(ParameterError, match="sample_period"):
        simulate(SHORT.replace(tracking={"sample_period": 0.015}))


def test_zero_order_hold_keeps_commands_constant_between_samples():
    """Under ZOH with period 5 dt, each robot turns by the same angle in every step of a hold
    interval (w constant) and moves the same arc length (v constant)."""
    p = SHORT.replace(tracking={"sample_period": 0.05})
    r = simulate(p, record_every=1)
    dphi = np.diff(r.state[:, :, 2], axis=0)
    ds = np.hypot(*np.diff(r.state[:, :, :2], axis=0).transpose(2, 0, 1))
    for start in range(0, 100, 5):
        block = slice(start, start + 5)
        assert np.ptp(dphi[block], axis=0).max() < 1e-12
        assert np.ptp(ds[block], axis=0).max() < 1e-12
    # ... and the commands do change between intervals
    assert np.ptp(dphi[0:10], axis=0).max() > 1e-6


def test_speed_and_turn_rate_saturation():
    p = SHORT.replace(tracking={"v_max": 0.3, "w_max": 1.0})
    r = simulate(p)
    step = np.hypot(*np.diff(r.state[:, :, :2], axis=0).transpose(2, 0, 1))
    turn = np.abs(np.diff(r.state[:, :, 2], axis=0))
    dt = p.scenario.dt
    # RK4 combines stage velocities with weights summing to one: |step| <= v_max dt.
    assert step.max() <= 0.3 * dt * (1 + 1e-12) and step.max() > 0.29 * dt
    assert turn.max() <= 1.0 * dt * (1 + 1e-12) and turn.max() > 0.99 * dt


def test_record_every_subsamples_frames_but_not_metrics():
    a = simulate(SHORT)
    b = simulate(SHORT, record_every=7)
    assert np.array_equal(b.state, a.state[list(range(0, 100, 7)) + [100]])
    assert a.summary["min_distance"] == b.summary["min_distance"]
    assert len(b.sample_t) == len(a.sample_t) == 101


def test_metrics_against_recorded_frames():
    """summary.json numbers recomputed from the trajectory with all pairs."""
    r = simulate(SHORT)
    P = r.state[..., :2]
    i, j = np.triu_indices(P.shape[1], k=1)
    dist = np.linalg.norm(P[:, i] - P[:, j], axis=-1)
    assert r.summary["min_distance"] == pytest.approx(dist.min(), rel=1e-12)
    assert r.summary["final_min_spacing"] == pytest.approx(dist[-1].min(), rel=1e-12)
    full = np.full((P.shape[1], P.shape[1]), np.inf)
    full[i, j] = full[j, i] = dist[-1]
    assert r.summary["final_mean_nearest_spacing"] == pytest.approx(full.min(axis=1).mean(),
                                                                    rel=1e-12)
    collided = {(a, b) for a, b, hit in zip(i, j, (dist < 2 * 0.05).any(axis=0)) if hit}
    assert collided  # the Fig. 5 start collides: the pair search among close robots is used
    assert r.summary["collisions"] == len(collided)
    rho = np.linalg.norm(r.desired - P, axis=-1)
    assert r.summary["max_tracking_error_final"] == pytest.approx(rho[r.t >= 0.9 - 1e-12].max(),
                                                                  rel=1e-12)


OBSTACLE_RUN = DEFAULT.replace(
    formation={"n_robots": 6, "alpha2": 0.0},
    reference={"type": "line", "position": [-2.0, 0.0], "velocity": [1.0, 0.0]},
    obstacles=[{"type": "circle", "center": [1.0, 0.0], "radius": 0.4},
               {"type": "rectangle", "min": [2.5, -1.0], "max": [3.0, 1.0]}],
    scenario={"duration": 6.0, "dt": 0.01, "initial_region": [-3.0, -2.0, -0.5, 0.5]})


def test_intrusions_are_counted_sample_by_sample():
    r = simulate(OBSTACLE_RUN)  # alpha2 = 0: the robots ignore the obstacles
    P = r.state[..., :2]
    inside_circle = np.linalg.norm(P - np.array([1.0, 0.0]), axis=-1) < 0.4
    inside_rect = (P[..., 0] > 2.5) & (P[..., 0] < 3.0) & (P[..., 1] > -1.0) & (P[..., 1] < 1.0)
    want = int(np.count_nonzero(inside_circle | inside_rect))
    assert want > 0 and r.summary["obstacle_intrusions"] == want


def test_obstacle_term_switches_only_near_obstacles():
    far = OBSTACLE_RUN.replace(formation={"alpha2": 2.0},
                               obstacles=[{"type": "circle", "center": [1.0, 30.0],
                                           "radius": 0.4}])
    a = simulate(far)
    b = simulate(far.replace(obstacles=[]))
    assert a.encounters == 0 and np.array_equal(a.state, b.state)
    near = OBSTACLE_RUN.replace(formation={"alpha2": 2.0})
    c = simulate(near)
    d = simulate(near.replace(obstacle_avoidance={"mode": "literal"}))
    assert c.encounters > 0 and not np.allclose(c.state, b.state)
    assert not np.allclose(c.state[-1], d.state[-1])
    again = simulate(near)
    assert np.array_equal(c.state, again.state)  # the angles come from the seeded generator


def test_obstacle_distance_geometry():
    obs = OBSTACLE_RUN.obstacles
    P = np.array([[1.0, 0.0], [1.0, 1.0], [2.75, 0.0], [2.0, 2.0], [3.5, 0.0]])
    want = [0.0, 0.6, 0.0, math.hypot(0.5, 1.0), 0.5]
    assert np.allclose(distance(P, obs), want, rtol=0, atol=1e-15)


def test_write_outputs(tmp_path):
    # 0.2 s = 21 frames: the GIF costs ~0.1 s per frame to render
    r = simulate(OBSTACLE_RUN.replace(scenario={"duration": 0.2}))
    files = write_outputs(r, tmp_path / "out", animate=True)
    names = sorted(f.name for f in files)
    assert names == sorted(["trajectory.npz", "summary.json", "trajectories.png", "spacing.png",
                            "trajectories.gif"])
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == names  # no temporaries left
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert list(summary) == list(metrics.SUMMARY_KEYS)
    assert summary["schema"] == "cno-analysis/simulate/1" and summary == r.summary
    with np.load(tmp_path / "out" / "trajectory.npz") as z:
        assert sorted(z.files) == ["desired", "reference", "state", "t"]
        T, N = len(r.t), 6
        assert z["state"].shape == (T, N, 3) and z["desired"].shape == (T, N, 2)
        assert z["reference"].shape == (T, 2) and np.array_equal(z["state"], r.state)
    for name in ("trajectories.png", "spacing.png"):
        assert (tmp_path / "out" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "out" / "trajectories.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_write_outputs_refuses_a_file_as_directory(tmp_path):
    f = tmp_path / "x"
    f.write_text("")
    with pytest.raises(InputError, match="not a directory"):
        write_outputs(simulate(SHORT), f)


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_scenarios_run(path):
    p = load(path)
    text = path.read_text()
    header = text.split("\n\n")[0]
    assert header.startswith("#") and "why" in header  # says what it reproduces and why
    r = simulate(p)
    assert r.status == "ok"
    assert r.summary["steps"] == round(p.scenario.duration / p.scenario.dt)


def test_fig5_flocks_at_the_origin():
    r = simulate(load(ROOT / "examples" / "fig5_flocking.toml"))
    centroid = r.state[-1, :, :2].mean(axis=0)
    spread0 = np.linalg.norm(r.state[0, :, :2] - r.state[0, :, :2].mean(axis=0), axis=1).max()
    spread = np.linalg.norm(r.state[-1, :, :2] - centroid, axis=1).max()
    assert np.linalg.norm(centroid) < 0.05 and spread < spread0 / 3
    assert r.summary["final_min_spacing"] > 0.1  # arranged: no two robots on top of each other


def test_simulate_package_imports_only_the_model_of_the_toolkit():
    """The witness must not run the code it tests: no import of the analyses (certify,
    formation, closed_loop, tracking, the step-size diagnostic) from cno_analysis/simulate/."""
    # progress: the one-kind-of-argument convention (cno_analysis/progress.py), no numerics
    allowed = {"errors", "params", "model", "outdir", "interrupt", "report", "progress"}
    for f in (ROOT / "cno_analysis" / "simulate").glob("*.py"):
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level >= 2:
                top = (node.module or "").split(".")[0]
                names = [top] if top else [a.name for a in node.names]
                assert set(names) <= allowed, (f.name, node.module, names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                mod = node.module or ""
                assert not mod.startswith("cno_analysis.") or \
                    mod.split(".")[1] in allowed | {"simulate"}, (f.name, mod)
            elif isinstance(node, ast.Import):
                for a in node.names:
                    assert not a.name.startswith("cno_analysis.") or \
                        a.name.split(".")[1] in allowed | {"simulate"}, (f.name, a.name)


def test_progress_bar_goes_to_stderr_only_when_asked(capsys):
    simulate(SHORT, progress=TerminalLines())
    err = capsys.readouterr().err
    assert "simulate [" in err and "100.0%" in err and "(100/100 steps)" in err
    simulate(SHORT)   # None (the default) is silent
    assert capsys.readouterr().err == ""
    lines = []
    simulate(SHORT, progress=lines.append)   # any callable taking a string
    assert all(isinstance(u, Update) for u in lines) and "(0/100 steps)" in lines[0]
    assert [u.final for u in lines].count(True) == 1 and lines[-1].final
    assert "(100/100 steps)" in lines[-1] and "done" in lines[-1]


def test_the_old_progress_flag_still_works_with_a_deprecation_warning(capsys):
    with pytest.warns(DeprecationWarning, match="progress=True"):
        simulate(SHORT, progress=True)
    assert "(100/100 steps)" in capsys.readouterr().err
    with pytest.warns(DeprecationWarning, match="progress=False"):
        simulate(SHORT, progress=False)
    assert capsys.readouterr().err == ""
    with pytest.raises(TypeError, match="`progress` must be a callable"):
        simulate(SHORT, progress="yes")


@pytest.mark.parametrize("mode", ["direction", "literal"])
def test_whole_run_compiled_matches_casadi_backend_through_encounters(mode):
    p = OBSTACLE_RUN.replace(formation={"alpha2": 2.0}, leader={"enabled": True},
                             obstacle_avoidance={"mode": mode},
                             scenario={"duration": 3.5})
    a = simulate(p)
    b = simulate(p, backend="casadi")
    assert a.encounters > 0 and a.encounters == b.encounters
    assert np.max(np.abs(a.state - b.state)) < tol.WHOLE_RUN_BACKENDS
    assert a.summary["obstacle_intrusions"] == b.summary["obstacle_intrusions"]


@pytest.mark.parametrize("leader", [False, True])
def test_spatial_reordering_of_large_swarms_is_invisible(monkeypatch, leader):
    """A large swarm runs internally in Morton order; the caller sees its own robot order,
    and the run equals the unsorted one up to the summation order's round-off."""
    from cno_analysis.simulate.initial import initial_state
    from cno_analysis.simulate.ordering import spatial_order
    n = 5000
    half = 0.5 * math.sqrt(n / 1.25)
    p = DEFAULT.replace(formation={"n_robots": n}, tracking={"v_max": 1.0},
                        leader={"enabled": leader},
                        scenario={"duration": 0.05, "initial_region": [-half, half, -half, half]})
    assert n >= tol.REORDER_MIN_N
    q0 = initial_state(p, np.random.default_rng(np.random.SeedSequence(0).spawn(2)[0]))
    order = spatial_order(q0[:, :2], 2.0, leader)
    assert sorted(order) == list(range(n)) and (not leader or order[0] == 0)
    a = simulate(p)
    monkeypatch.setattr(tol, "REORDER_MIN_N", 10 ** 9)
    b = simulate(p)
    assert np.array_equal(a.state[0], q0) and np.array_equal(b.state[0], q0)
    assert np.max(np.abs(a.state - b.state)) < tol.WHOLE_RUN_BACKENDS
    assert a.summary["collisions"] == b.summary["collisions"]
    assert a.summary["min_distance"] == pytest.approx(b.summary["min_distance"], rel=1e-12)


def test_benchmark_script_runs_at_tiny_sizes():
    """benchmarks/bench_simulate.py cannot rot: its scenarios, the compiled timing and the
    numpy + cKDTree baseline (whose force formula it checks against the model) run."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("bench_simulate",
                                                  ROOT / "benchmarks" / "bench_simulate.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    for name in ("fig5", "spread", "short-range", "h_stable"):
        p = bench.scenario(name, 30, 2)
        m = bench.time_compiled(p)
        assert m["steps"] == 2 and m["wall"] > 0 and m["stepping"] > 0
        assert bench.time_numpy_ckdtree(p, m["frames"], samples=2) > 0
        assert all(x > 0 for x in bench.time_step_only(p, 1, reps=1))


def test_a_run_loads_none_of_the_analyses():
    """At run time too: simulating loads no module of the analyses (a fresh interpreter)."""
    code = ("import sys\n"
            "from cno_analysis.params import DEFAULT\n"
            "from cno_analysis.simulate import simulate\n"
            "simulate(DEFAULT.replace(scenario={'duration': 0.05}))\n"
            "print(' '.join(sorted(m for m in sys.modules if m.startswith('cno_analysis'))))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    loaded = {m.split(".")[1] for m in out if "." in m}
    assert loaded <= {"simulate", "model", "errors", "params", "outdir", "status", "progress"}, loaded


def test_progress_line_starts_before_the_first_step_and_shows_rate_and_eta(capsys):
    simulate(SHORT, progress=TerminalLines())
    err = capsys.readouterr().err
    first = err.split("\r")[1]
    assert "  0.0% (0/100 steps)" in first  # drawn before any step is taken
    last = err.rstrip("\n").split("\r")[-1]
    assert "(100/100 steps)" in last and "elapsed" in last and "done" in last
    assert "steps/s" in last and "robot-steps/s" in last
    assert err.endswith("\n") and err.count("\n") == 1


def test_progress_line_shows_an_eta_while_running():
    import io

    from cno_analysis.simulate.progress import ProgressBar, format_duration
    bar = ProgressBar(100, 10, progress=io.StringIO().write)
    line = bar.line(25, bar.t0 + 5.0)  # 25 steps in 5 s: 75 left at 5 steps/s
    assert "ETA 0:15" in line and "5 steps/s (50 robot-steps/s)" in line and "0:05 elapsed" in line
    assert format_duration(3725) == "1:02:05" and format_duration(float("nan")) == "?"


def test_progress_line_is_closed_before_an_error_propagates(capsys, monkeypatch):
    """A failing run ends the progress line with a newline, so the CLI's error (or
    "interrupted") message starts on its own line."""
    from cno_analysis.simulate import backends

    calls = []
    real = backends.CompiledBackend.rk4

    def failing(self, *a):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, *a)
    monkeypatch.setattr(backends.CompiledBackend, "rk4", failing)
    with pytest.raises(KeyboardInterrupt):
        simulate(SHORT, progress=TerminalLines())
    err = capsys.readouterr().err
    assert err.startswith("\rsimulate [") and err.endswith("\n") and err.count("\n") == 1


def _cli_on_a_terminal(*args):
    """Run the CLI with stderr on a pseudo-terminal; returns (exit code, what it drew)."""
    import os
    import pty

    master, slave = pty.openpty()
    try:
        proc = subprocess.Popen([sys.executable, "-m", "cno_analysis", *args],
                                stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        return proc.wait(), b"".join(chunks).decode(errors="replace")
    finally:
        os.close(master)


def test_cli_progress_on_a_terminal_and_quiet(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[scenario]\nduration = 0.5\n")
    code, drawn = _cli_on_a_terminal("simulate", str(f), "--out", str(tmp_path / "a"))
    assert code == 0 and "simulate [" in drawn and "elapsed" in drawn
    code, drawn = _cli_on_a_terminal("simulate", str(f), "--out", str(tmp_path / "b"),
                                     "--quiet")
    assert code == 0 and "simulate [" not in drawn


def test_default_thread_count_is_two_for_large_swarms_unless_the_other_core_is_busy(
        monkeypatch):
    """Two threads from PARALLEL_FROM_N robots on, one below; one when every other core has a
    runnable process (a second thread would wait for its turn); unknown load: two."""
    from cno_analysis.simulate import host

    monkeypatch.setattr(host.os, "cpu_count", lambda: 2)
    for running, want in ((1, 2), (2, 1), (5, 1), (None, 2)):
        monkeypatch.setattr(host, "runnable_processes", lambda r=running: r)
        assert host.default_threads(host.PARALLEL_FROM_N) == want
        assert host.default_threads(host.PARALLEL_FROM_N - 1) == 1
    # one quiet look among the three is enough: a short-lived process does not count
    looks = iter([3, 1, 3])
    monkeypatch.setattr(host, "runnable_processes", lambda: next(looks))
    assert host.default_threads(10 ** 5) == 2
    monkeypatch.setattr(host.os, "cpu_count", lambda: 1)
    assert host.default_threads(10 ** 5) == 1
    monkeypatch.undo()
    running = host.runnable_processes()   # this process is running: at least 1 on Linux
    assert running is None or running >= 1


def test_the_loop_collects_young_cyclic_garbage_and_restores_the_collector():
    """The RK4 loop runs without the cyclic collector's full passes (host.
    young_collections_only) but still frees cyclic garbage made during the run (here by the
    reference callable, 3 cycles a step over 1000 steps: at most GC_YOUNG_OBJECTS of them alive
    at once, not all 3000), and leaves the collector enabled or disabled as it found it."""
    import gc
    import weakref

    from cno_analysis.simulate import host

    alive = []

    class Node:
        pass

    def reference(t):
        a, b = Node(), Node()
        a.other, b.other = b, a           # a reference cycle, garbage once returned
        alive.append(weakref.ref(a))
        return np.zeros(2), np.zeros(2)

    p = DEFAULT.replace(formation={"n_robots": 3}, scenario={"duration": 10.0, "dt": 0.01})
    peak = 0
    original = host.young_collection

    def watched():
        nonlocal peak
        peak = max(peak, sum(r() is not None for r in alive))
        original()

    for enabled in (True, False):
        alive.clear()
        peak = 0
        (gc.enable if enabled else gc.disable)()
        try:
            host.young_collection = watched
            r = simulate(p, reference=reference)
            assert gc.isenabled() == enabled
        finally:
            host.young_collection = original
            gc.enable()
        assert r.status == "ok" and len(alive) >= 3000
        assert 0 < peak <= host.GC_YOUNG_OBJECTS + 10
