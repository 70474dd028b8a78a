"""``--out`` of ``report`` and ``simulate``: refused before any work when unusable, a report never
deletes a directory that is not an earlier report, and ``simulate`` writes its files with
unique temporaries, the umask's modes and no stale animation."""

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
from cno_analysis.report import build
from cno_analysis.simulate import outputs, simulate, write_outputs

ROOT = Path(__file__).resolve().parents[1]
H_STABLE = ROOT / "reports" / "sources" / "h_stable.toml"
TINY = params.DEFAULT.replace(formation={"n_robots": 3}, scenario={"duration": 0.05})

# Runs the CLI exactly as ``python -m cno_analysis`` would, after patching the module named by
# argv[1]: "guard" makes the work itself (gathering a report, running a simulation) exit 99, so
# exit 2 proves the refusal came first; "cheap" shrinks the report to its verdict section.
_RUNNER = textwrap.dedent("""
    import runpy, sys
    mode = sys.argv.pop(1)
    from cno_analysis.report import build
    import cno_analysis.simulate as sim
    if mode == "guard":
        def work(*a, **k):
            sys.exit(99)
        build.gather = work
        sim.simulate = work
    elif mode == "cheap":
        from cno_analysis import check
        build.SECTION_BUILDERS = [("verdict", build._section_verdict)]
        build.run_check = lambda p: check.run_check(p, providers=check.PROVIDERS[:3])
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
    mp.setattr(build, "SECTION_BUILDERS", [("verdict", build._section_verdict)])
    mp.setattr(build, "run_check",
               lambda p: check.run_check(p, providers=check.PROVIDERS[:3]))
    try:
        yield build.gather(params.DEFAULT)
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
        build.write_report(cheap_report, proj)
    assert _snapshot(proj) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["proj"]  # no temporary left behind
    monkeypatch.chdir(proj)
    with pytest.raises(InputError, match="current directory"):
        build.write_report(cheap_report, ".")
    with pytest.raises(InputError, match="must not be empty"):
        build.write_report(cheap_report, "")
    assert _snapshot(proj) == before


def test_write_report_refuses_the_directory_of_its_source(tmp_path, cheap_report):
    out = _fake_report_dir(tmp_path / "r")
    src = out / "params.toml"
    src.write_text("")
    rep = build.Report(cheap_report.params, str(src), cheap_report.check,
                       cheap_report.sections, cheap_report.figures, cheap_report.captions)
    with pytest.raises(InputError, match="holds the input file"):
        build.write_report(rep, out)
    assert src.exists()


def test_write_report_replaces_an_earlier_report_with_the_umask_modes(tmp_path, cheap_report,
                                                                      umask027):
    out = _fake_report_dir(tmp_path / "r")
    (out / "stale.png").write_text("old")
    assert build.write_report(cheap_report, out) == out.resolve()
    assert not (out / "stale.png").exists() and (out / "report.html").read_text() != "old"
    assert outdir.is_report_dir(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no .tmp / .old left
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    assert stat.S_IMODE((out / "figures").stat().st_mode) == 0o750
    for name in ("report.html", "report.md", "report.json"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o640, name
    build.write_report(cheap_report, out)  # and again over its own output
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
    monkeypatch.setattr(build.os, "rename", rename)
    with pytest.raises(OSError, match="simulated failure"):
        build.write_report(cheap_report, out)
    monkeypatch.undo()
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


# --------------------------------------------------------------------------- write_outputs


@pytest.fixture(scope="module")
def tiny_run():
    return simulate(TINY, progress=False)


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


def test_gif_temporaries_are_unique_and_end_in_gif(tmp_path):
    target = tmp_path / "trajectories.gif"
    names = {outputs._temp_path(target, suffix=".tmp.gif") for _ in range(5)}
    assert len(names) == 5
    for n in names:
        assert n.parent == tmp_path and n.name.startswith(".trajectories.gif.")
        assert n.suffix == ".gif"  # the GIF writer picks the format from the extension


def test_two_overlapping_animated_writes_into_one_directory(tmp_path, monkeypatch, tiny_run):
    # the second write runs while the first is saving its GIF, as two concurrent runs would;
    # with one fixed temporary name the inner write removed the outer one's file
    from cno_analysis.report import sim_figures

    out = tmp_path / "out"
    seen = []

    def save(result, path):
        seen.append(Path(path))
        Path(path).write_bytes(b"GIF89a" + bytes([len(seen)]))
        if len(seen) == 1:
            write_outputs(tiny_run, out, animate=True)
    monkeypatch.setattr(sim_figures, "save_animation", save)
    write_outputs(tiny_run, out, animate=True)
    assert len(seen) == 2 and seen[0] != seen[1]
    assert (out / "trajectories.gif").read_bytes() == b"GIF89a\x01"  # the last to finish
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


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
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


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
