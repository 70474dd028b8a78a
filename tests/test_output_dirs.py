"""``--out`` of ``report`` and ``simulate``: refused before any work when unusable, a report never
deletes a directory that is not an earlier report, and ``simulate`` leaves one run's complete
set or the previous one unchanged (interrupted, killed, concurrent, full disk), with the
umask's modes, no stale animation and no stale temporaries."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cno_analysis import outdir, params
from cno_analysis.errors import InputError
from cno_analysis.outdir import check_output_dir
from cno_analysis.report import assemble, sections_check, write
from cno_analysis.report import run_outputs as outputs, write_outputs
from cno_analysis.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
H_STABLE = ROOT / "reports" / "sources" / "h_stable.toml"
TINY = params.DEFAULT.replace(formation={"n_robots": 3}, scenario={"duration": 0.05})

# Runs the CLI exactly as ``python -m cno_analysis`` would, after patching the module named by
# argv[1]: "guard" makes the work itself (gathering a report, running a simulation) exit 99, so
# exit 2 proves the refusal came first; "cheap" shrinks the report to its verdict section.
_RUNNER = textwrap.dedent("""
    import runpy, sys
    mode = sys.argv.pop(1)
    from cno_analysis.report import assemble, sections_check, write
    import cno_analysis.simulate as sim
    if mode == "guard":
        def work(*a, **k):
            sys.exit(99)
        write.gather = work
        sim.simulate = work
    elif mode == "cheap":
        from cno_analysis import check
        assemble.SECTION_BUILDERS = [("verdict", sections_check.section_verdict)]
        assemble.run_check = lambda p: check.run_check(p, providers=check.PROVIDERS[:3])
    sys.argv[0] = "cno-analysis"
    runpy.run_module("cno_analysis", run_name="__main__", alter_sys=True)
""")


def _cli(*args, cwd=None, mode=None):
    cmd = [sys.executable, "-m", "cno_analysis", *args] if mode is None else \
        [sys.executable, "-c", _RUNNER, mode, *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=300)


def _refused(r, *words):
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0, r.stderr
    for w in ("--out", *words):
        assert w in r.stderr, r.stderr


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _fake_report_dir(d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "report.json").write_text(json.dumps({"schema": "cno-analysis/check/1", "report": {}}))
    (d / "report.html").write_text("old")
    return d


@pytest.fixture
def proj(tmp_path):
    """The audit's case: a folder holding the parameter file and the user's notes."""
    d = tmp_path / "proj"
    d.mkdir()
    (d / "params.toml").write_text(H_STABLE.read_text())
    (d / "notes.txt").write_text("x\n")
    return d


@pytest.fixture(scope="module")
def cheap_report():
    """A report of the verdict section only (the pairwise checks): enough to write one."""
    from cno_analysis import check

    mp = pytest.MonkeyPatch()
    mp.setattr(assemble, "SECTION_BUILDERS", [("verdict", sections_check.section_verdict)])
    mp.setattr(assemble, "run_check",
               lambda p: check.run_check(p, providers=check.PROVIDERS[:3]))
    try:
        yield assemble.gather(params.DEFAULT)
    finally:
        mp.undo()


@pytest.fixture
def umask027():
    old = os.umask(0o027)
    try:
        yield 0o027
    finally:
        os.umask(old)


# --------------------------------------------------------------------------- check_output_dir


@pytest.mark.parametrize("kind", ["report", "simulate"])
def test_empty_path_is_refused(kind):
    with pytest.raises(InputError, match=r"^--out '': must not be empty"):
        check_output_dir("", kind=kind)


@pytest.mark.parametrize("kind", ["report", "simulate"])
def test_a_file_or_a_path_under_a_file_is_refused(tmp_path, kind):
    f = tmp_path / "afile"
    f.write_text("keep")
    with pytest.raises(InputError, match="exists and is not a directory"):
        check_output_dir(f, kind=kind)
    with pytest.raises(InputError, match="afile.* exists and is not a directory"):
        check_output_dir(f / "sub", kind=kind)
    assert f.read_text() == "keep"


@pytest.mark.parametrize("kind", ["report", "simulate"])
def test_unwritable_directory_or_ancestor_is_refused(tmp_path, monkeypatch, kind):
    locked = tmp_path / "locked"
    locked.mkdir()
    # as root os.access says yes to everything, so decide writability here
    monkeypatch.setattr(outdir, "_writable", lambda p: Path(p) != locked)
    with pytest.raises(InputError, match="not writable"):
        check_output_dir(locked, kind=kind)
    with pytest.raises(InputError, match="cannot create it: .*locked.* is not writable"):
        check_output_dir(locked / "new" / "deeper", kind=kind)
    assert check_output_dir(tmp_path / "other", kind=kind) == (tmp_path / "other").resolve()


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_directory_is_refused_for_real(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    try:
        for kind in ("report", "simulate"):
            with pytest.raises(InputError, match="not writable"):
                check_output_dir(locked / "out", kind=kind)
    finally:
        locked.chmod(0o755)


def test_report_refuses_the_current_directory_and_its_ancestors(tmp_path, monkeypatch):
    here = tmp_path / "a" / "b"
    here.mkdir(parents=True)
    monkeypatch.chdir(here)
    for value in (".", str(here), "..", str(tmp_path / "a"), "./"):
        with pytest.raises(InputError, match="current directory or one of its ancestors"):
            check_output_dir(value, kind="report")
    assert check_output_dir("sub", kind="report") == here.resolve() / "sub"
    assert check_output_dir(".", kind="simulate") == here.resolve()  # keeps other files


def test_report_refuses_a_directory_holding_the_input(proj):
    before = _snapshot(proj)
    with pytest.raises(InputError, match="holds the input file"):
        check_output_dir(proj, kind="report", inputs=[proj / "params.toml"])
    _fake_report_dir(proj)  # even an earlier report must not take the input with it
    with pytest.raises(InputError, match="holds the input file"):
        check_output_dir(proj, kind="report", inputs=[str(proj / "params.toml")])
    assert (proj / "params.toml").read_bytes() == before["params.toml"]


def test_report_refuses_a_directory_holding_a_symlinked_input(tmp_path):
    real = tmp_path / "real.toml"
    real.write_text("")
    out = tmp_path / "out"
    _fake_report_dir(out)
    (out / "link.toml").symlink_to(real)
    with pytest.raises(InputError, match="holds the input file"):
        check_output_dir(out, kind="report", inputs=[out / "link.toml"])


def test_report_refuses_a_non_empty_directory_that_is_not_a_report(tmp_path):
    d = tmp_path / "mine"
    d.mkdir()
    (d / "notes.txt").write_text("x")
    with pytest.raises(InputError) as err:
        check_output_dir(d, kind="report")
    msg = str(err.value)
    assert msg.startswith(f"--out {str(d)!r}: is not empty (notes.txt)")
    assert "replaces its output directory whole" in msg and "empty or new directory" in msg
    assert "\n" not in msg
    # report.json alone is not enough: it must be the report's
    for text in ("not json", json.dumps({"schema": "cno-analysis/check/1"}),
                 json.dumps({"schema": "other/1", "report": {}}), json.dumps([1])):
        (d / "report.json").write_text(text)
        with pytest.raises(InputError, match="is not an earlier report"):
            check_output_dir(d, kind="report")


def test_report_accepts_new_empty_and_earlier_report_directories(tmp_path):
    assert check_output_dir(tmp_path / "new" / "deeper", kind="report") == \
        (tmp_path / "new" / "deeper").resolve()
    (tmp_path / "empty").mkdir()
    assert check_output_dir(tmp_path / "empty", kind="report") == (tmp_path / "empty").resolve()
    old = _fake_report_dir(tmp_path / "old")
    assert check_output_dir(old, kind="report", inputs=[H_STABLE]) == old.resolve()
    committed = ROOT / "reports" / "h_stable"
    if (committed / "report.json").exists():
        assert outdir.is_report_dir(committed)


def test_simulate_accepts_a_non_empty_directory(proj):
    assert check_output_dir(proj, kind="simulate") == proj.resolve()


def test_unknown_kind_is_a_programming_error(tmp_path):
    with pytest.raises(ValueError, match="kind"):
        check_output_dir(tmp_path, kind="check")


# --------------------------------------------------------------------------- write_report


def test_write_report_refuses_what_check_output_dir_refuses(tmp_path, monkeypatch, proj,
                                                           cheap_report):
    before = _snapshot(proj)
    with pytest.raises(InputError, match="is not empty"):
        write.write_report(cheap_report, proj)
    assert _snapshot(proj) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["proj"]  # no temporary left behind
    monkeypatch.chdir(proj)
    with pytest.raises(InputError, match="current directory"):
        write.write_report(cheap_report, ".")
    with pytest.raises(InputError, match="must not be empty"):
        write.write_report(cheap_report, "")
    assert _snapshot(proj) == before


def test_write_report_refuses_the_directory_of_its_source(tmp_path, cheap_report):
    out = _fake_report_dir(tmp_path / "r")
    src = out / "params.toml"
    src.write_text("")
    rep = assemble.Report(cheap_report.params, str(src), cheap_report.check,
                       cheap_report.sections, cheap_report.figures, cheap_report.captions)
    with pytest.raises(InputError, match="holds the input file"):
        write.write_report(rep, out)
    assert src.exists()


def test_write_report_replaces_an_earlier_report_with_the_umask_modes(tmp_path, cheap_report,
                                                                      umask027):
    out = _fake_report_dir(tmp_path / "r")
    (out / "stale.png").write_text("old")
    assert write.write_report(cheap_report, out) == out.resolve()
    assert not (out / "stale.png").exists() and (out / "report.html").read_text() != "old"
    assert outdir.is_report_dir(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no .tmp / .old left
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    assert stat.S_IMODE((out / "figures").stat().st_mode) == 0o750
    for name in ("report.html", "report.md", "report.json"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o640, name
    write.write_report(cheap_report, out)  # and again over its own output
    assert outdir.is_report_dir(out)


def test_write_report_restores_the_earlier_report_when_the_swap_fails(tmp_path, monkeypatch,
                                                                      cheap_report):
    out = _fake_report_dir(tmp_path / "r")
    before = _snapshot(out)
    real_rename = os.rename

    def rename(src, dst):
        if Path(src).name.endswith(".tmp"):
            raise OSError(5, "simulated failure")
        return real_rename(src, dst)
    monkeypatch.setattr(write.os, "rename", rename)
    with pytest.raises(OSError, match="simulated failure"):
        write.write_report(cheap_report, out)
    monkeypatch.undo()
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


# --------------------------------------------------------------------------- write_outputs


@pytest.fixture(scope="module")
def tiny_run():
    return simulate(TINY)


def test_write_outputs_modes_follow_the_umask(tmp_path, tiny_run, umask027):
    files = write_outputs(tiny_run, tmp_path / "out", animate=True)
    assert sorted(f.name for f in files) == sorted(p.name for p in (tmp_path / "out").iterdir())
    assert "trajectories.gif" in {f.name for f in files}
    for f in files:
        assert stat.S_IMODE(f.stat().st_mode) == 0o640, f.name


def test_write_outputs_removes_a_stale_animation_and_keeps_other_files(tmp_path, tiny_run):
    out = tmp_path / "out"
    out.mkdir()
    (out / "trajectories.gif").write_bytes(b"GIF89a old run")
    (out / "notes.txt").write_text("mine")
    files = write_outputs(tiny_run, out, animate=False)
    assert not (out / "trajectories.gif").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in out.iterdir()) == sorted([f.name for f in files] + ["notes.txt"])


def test_the_animation_is_written_under_a_gif_name(tmp_path, monkeypatch, tiny_run):
    # the GIF writer picks the format from the extension
    from cno_analysis.report import sim_figures

    seen = []

    def save(result, path):
        seen.append(Path(path))
        Path(path).write_bytes(b"GIF89a")
    monkeypatch.setattr(sim_figures, "save_animation", save)
    write_outputs(tiny_run, tmp_path / "out", animate=True)
    assert seen[0].suffix == ".gif" and seen[0].parent != tmp_path / "out"
    assert (tmp_path / "out" / "trajectories.gif").read_bytes() == b"GIF89a"


def test_a_second_writer_into_the_same_directory_is_refused(tmp_path, monkeypatch, tiny_run):
    # the second write starts while the first is saving its GIF, as two concurrent runs would;
    # it is refused with a clear message and the first one's set is whole
    from cno_analysis.report import sim_figures

    out = tmp_path / "out"
    refused = []

    def save(result, path):
        Path(path).write_bytes(b"GIF89a first")
        with pytest.raises(InputError, match="another cno-analysis simulate is writing") as e:
            write_outputs(tiny_run, out, animate=True)
        refused.append(str(e.value))
    monkeypatch.setattr(sim_figures, "save_animation", save)
    write_outputs(tiny_run, out, animate=True)
    assert len(refused) == 1
    assert (out / "trajectories.gif").read_bytes() == b"GIF89a first"
    assert sorted(p.name for p in out.iterdir()) == sorted(outputs.OUTPUT_NAMES)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("where", ["spacing", "save_animation"])
def test_a_failed_or_interrupted_write_leaves_no_temporaries(tmp_path, monkeypatch, tiny_run,
                                                             where):
    from cno_analysis.report import sim_figures

    class Fig:  # writes half a PNG, then is interrupted
        def savefig(self, fh, **kw):
            fh.write(b"partial")
            raise KeyboardInterrupt

        def clear(self):
            pass

    def save(result, path):
        Path(path).write_bytes(b"partial")
        raise KeyboardInterrupt
    monkeypatch.setattr(sim_figures, where,
                        save if where == "save_animation" else lambda result: Fig())
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        write_outputs(tiny_run, out, animate=True)
    assert not out.exists()  # created for this run, nothing written: removed again
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.fixture
def earlier_run(tmp_path, tiny_run):
    """A folder holding a complete earlier run (with its animation), and its bytes."""
    out = tmp_path / "out"
    write_outputs(tiny_run, out, animate=True)
    return out, _snapshot(out)


@pytest.mark.parametrize("where", ["spacing", "save_animation", "summary"])
def test_an_interrupted_write_leaves_the_earlier_run_unchanged(tmp_path, monkeypatch,
                                                               tiny_run, earlier_run, where):
    """Ctrl-C while the new set is being written: the folder still holds the earlier set, byte
    for byte (no new trajectory.npz beside old PNGs), and no temporary anywhere."""
    from cno_analysis.report import sim_figures
    out, before = earlier_run

    def interrupt(*a, **k):
        raise KeyboardInterrupt
    if where == "summary":
        monkeypatch.setattr(outputs, "dumps", interrupt)
    else:
        monkeypatch.setattr(sim_figures, where, interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_outputs(tiny_run, out, animate=True)
    assert _snapshot(out) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_a_new_run_replaces_an_earlier_one_whole(tmp_path, earlier_run):
    """A folder of an earlier run is swapped for the new set: a new directory (inode), the
    new files only (the earlier animation gone with a run that has none)."""
    out, before = earlier_run
    inode = out.stat().st_ino
    other = simulate(TINY.replace(scenario={"seed": 7}))
    write_outputs(other, out, animate=False)
    assert out.stat().st_ino != inode
    after = _snapshot(out)
    assert sorted(after) == sorted(set(outputs.OUTPUT_NAMES) - {"trajectories.gif"})
    assert after["trajectory.npz"] != before["trajectory.npz"]
    assert json.loads(after["summary.json"])["wall_time_s"] == pytest.approx(
        sum(json.loads(after["summary.json"])[k]
            for k in ("setup_time_s", "stepping_time_s", "output_time_s")))


_KILLED_WRITER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from cno_analysis import params
    from cno_analysis.report import sim_figures
    from cno_analysis.report import write_outputs
    from cno_analysis.simulate import simulate
    def save(result, path):
        Path(path).write_bytes(b"GIF89a partial")
        print("writing", flush=True)
        time.sleep(60)
    sim_figures.save_animation = save
    r = simulate(params.DEFAULT.replace(formation={"n_robots": 3}, scenario={"duration": 0.05}))
    write_outputs(r, sys.argv[1], animate=True)
""")


def test_sigkill_during_animate_leaves_the_earlier_run_and_a_rerun_cleans_up(tmp_path,
                                                                            tiny_run,
                                                                            earlier_run):
    import signal

    out, before = earlier_run
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(out)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        # while it writes, a concurrent CLI run into the folder is refused before any work
        r = _cli("simulate", str(ROOT / "examples" / "static.toml"), "--out", str(out))
        assert r.returncode == 2 and "another cno-analysis simulate" in r.stderr, r.stderr
        assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert _snapshot(out) == before
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert stale  # what the killed writer left: its temporary set beside the folder
    write_outputs(tiny_run, out, animate=False)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        set(outputs.OUTPUT_NAMES) - {"trajectories.gif"})


def test_temporaries_of_older_versions_are_removed(tmp_path, tiny_run):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for name in (".trajectories.gif.abc123.tmp.gif", ".trajectories.png.x1y2.tmp",
                 ".summary.json.q.tmp"):
        (out / name).write_bytes(b"partial")
    write_outputs(tiny_run, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        set(outputs.OUTPUT_NAMES) - {"trajectories.gif"} | {"notes.txt"})


def _limited(nbytes):
    import resource

    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return set_limit


def test_a_file_size_limit_gives_one_line_exit_1_and_keeps_the_earlier_run(tmp_path,
                                                                           earlier_run):
    """``ulimit -f``: the write fails with EFBIG (Python ignores SIGXFSZ); one line, exit 1,
    the earlier run untouched, no temporary."""
    out, before = earlier_run
    scenario = tmp_path / "s.toml"
    scenario.write_text("[formation]\nn_robots = 30\n[scenario]\nduration = 0.3\n")
    r = subprocess.run([sys.executable, "-m", "cno_analysis", "simulate", str(scenario),
                        "--out", str(out)], capture_output=True, text=True, timeout=300,
                       preexec_fn=_limited(20_000))
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0, r.stderr
    assert "File too large" in r.stderr
    assert _snapshot(out) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_check_into_a_full_stdout_gives_one_line_and_exit_1():
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "cno_analysis", "check", "--json"], stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0, r.stderr
    assert "No space left on device" in r.stderr


def test_write_outputs_refuses_an_empty_path(tiny_run, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match="must not be empty"):
        write_outputs(tiny_run, "")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- the CLI
# These need cli.py to call check_output_dir right after loading the parameters.


def test_cli_report_into_a_users_folder_is_refused_untouched(proj):
    before = _snapshot(proj)
    r = _cli("report", str(proj / "params.toml"), "--out", str(proj))
    _refused(r, "holds the input file")
    assert _snapshot(proj) == before


def test_cli_report_refuses_a_non_report_folder_before_any_work(proj, tmp_path):
    (proj / "params.toml").rename(tmp_path / "params.toml")
    before = _snapshot(proj)
    r = _cli("report", str(tmp_path / "params.toml"), "--out", str(proj), mode="guard")
    _refused(r, "is not empty", "empty or new directory")
    assert _snapshot(proj) == before


def test_cli_report_refuses_the_current_directory(proj):
    before = _snapshot(proj)
    r = _cli("report", "params.toml", "--out", ".", cwd=proj, mode="guard")
    _refused(r, "current directory")
    assert _snapshot(proj) == before


@pytest.mark.parametrize("command", ["report", "simulate"])
def test_cli_refuses_a_file_or_empty_out_before_any_work(tmp_path, command):
    f = tmp_path / "afile"
    f.write_text("keep")
    r = _cli(command, str(H_STABLE), "--out", str(f), mode="guard")
    _refused(r, "not a directory")
    assert f.read_text() == "keep"
    r = _cli(command, str(H_STABLE), "--out", "", cwd=tmp_path, mode="guard")
    _refused(r, "must not be empty")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_cli_report_over_an_earlier_report(tmp_path):
    out = _fake_report_dir(tmp_path / "r")
    r = _cli("report", str(H_STABLE), "--out", str(out), mode="cheap")
    assert r.returncode == 0, r.stderr
    assert outdir.is_report_dir(out) and (out / "report.html").read_text() != "old"
