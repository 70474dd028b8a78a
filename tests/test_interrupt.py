"""Ctrl-C gives exactly one line on stderr and exit code 130, whatever the libraries print or
do with the KeyboardInterrupt (CasADi's CVODES printed ``rhs failed: KeyboardInterrupt`` and
``At t = ..., the right-hand side routine failed`` in about one run in ten)."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

LINE = "cno-analysis check: interrupted; nothing more was written"

# a stand-in for `check` that is interrupted the way the libraries are; deterministic:
# the SIGINT is sent by the process to itself at a known point
_SCRIPT = textwrap.dedent("""
    import os, signal, sys
    from cno_analysis import cli

    def interrupted_inside_a_library(args):
        print("partial table", flush=True)
        try:
            os.kill(os.getpid(), signal.SIGINT)
        except KeyboardInterrupt:
            # what CVODES / ctypes do: report it on the C-level stderr and in Python, then
            # raise something else
            os.write(2, b"rhs failed: KeyboardInterrupt\\n")
            os.write(1, b"At t = 0.1, the right-hand side routine failed\\n")
            print("Exception ignored in: <callback>", file=sys.stderr)
            raise RuntimeError("the right-hand side routine failed")

    def interrupt_swallowed(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
        except KeyboardInterrupt:
            print("Exception ignored in: <callback>", file=sys.stderr)
        print("verdict: pass")   # the work went on and finished
        return 0

    def interrupted_inside_exec(args):
        # dataclasses and namedtuple build methods with exec(): a lazy import may be in one
        exec("import os, signal\\nos.kill(os.getpid(), signal.SIGINT)\\nfor i in range(9): pass")

    cli._COMMANDS["check"] = {"raise": interrupted_inside_a_library,
                              "swallow": interrupt_swallowed,
                              "exec": interrupted_inside_exec}[sys.argv[1]]
    code = cli.main(["check"])
    print("after main", file=sys.stderr)   # streams are back once main returns
    sys.exit(code)
""")


@pytest.mark.parametrize("mode", ["raise", "swallow", "exec"])
def test_ctrl_c_inside_a_library_gives_one_line_and_exit_130(mode, tmp_path):
    # run with -m, as `python -m cno_analysis` is: CPython then kills itself with SIGINT at exit
    # (status -2) when an interrupt was raised inside exec() of a string, even a caught one
    (tmp_path / "interrupt_probe.py").write_text(_SCRIPT)
    r = subprocess.run([sys.executable, "-m", "interrupt_probe", mode], capture_output=True,
                       text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 130, r.stderr
    lines = r.stderr.splitlines()
    assert lines[-1] == "after main"
    (line,) = lines[:-1]
    expected = LINE if mode != "swallow" else (
        "cno-analysis check: interrupted after its outputs were written whole")
    assert line == expected
    assert "partial table" in r.stdout or mode != "raise"     # written before the interrupt
    assert "right-hand side" not in r.stdout and "verdict" not in r.stdout


def test_in_process_main_leaves_the_streams_as_they_were(capsys, monkeypatch):
    # without a SIGINT nothing is silenced; a requested interrupt prints through sys.stderr
    from cno_analysis import cli, interrupt

    def flagged(args):
        monkeypatch.setattr(interrupt, "_requested", True)
        raise KeyboardInterrupt
    monkeypatch.setitem(cli._COMMANDS, "check", flagged)
    assert cli.main(["check"]) == 130
    assert not interrupt.silenced()
    assert capsys.readouterr().err.strip() == LINE


@pytest.mark.parametrize("delay", [1.2, 2.0, 4.0])
def test_ctrl_c_stops_report_with_one_line_and_writes_nothing(tmp_path, delay):
    # the real thing: SIGINT at 1.2 s lands in the tracking section's CVODES runs (where
    # "rhs failed: KeyboardInterrupt" came from), later ones in the formation and figures
    out = tmp_path / "r"
    p = subprocess.Popen([sys.executable, "-m", "cno_analysis", "report", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.strip() == "cno-analysis report: interrupted; nothing more was written"
    assert not out.exists()


# Ctrl-C before cli.main has installed its handler: while the entry imports the interrupt
# module, while it imports the CLI (numpy, CasADi come later, on first use), while argparse
# runs. The SIGINT is sent by the child to itself at that point, so the test is deterministic.
_EARLY = textwrap.dedent("""
    import builtins, os, signal, sys

    where = sys.argv[1]
    real_import = builtins.__import__

    def interrupting_import(name, globals=None, locals=None, fromlist=(), level=0):
        # `from . import interrupt` / `from .cli import main` inside _entry.run
        if level == 1 and (where in (fromlist or ()) or name == where):
            builtins.__import__ = real_import
            os.kill(os.getpid(), signal.SIGINT)
        return real_import(name, globals, locals, fromlist, level)

    from cno_analysis import _entry
    if where == "parse":   # cli.main parses the arguments before it installs its handler
        from cno_analysis import cli
        real_parser = cli.build_parser

        def interrupted_parser():
            os.kill(os.getpid(), signal.SIGINT)
            return real_parser()
        cli.build_parser = interrupted_parser
    else:
        builtins.__import__ = interrupting_import
    sys.exit(_entry.run(["check", "--json"]))
""")


@pytest.mark.parametrize("where", ["interrupt", "cli", "parse"])
def test_ctrl_c_before_the_cli_handler_is_one_line_and_exit_130(where, tmp_path):
    script = tmp_path / "early.py"
    script.write_text(_EARLY)
    # A shell starts a background job (`pytest ... &`) with SIGINT ignored, and an ignored
    # signal stays ignored across exec: the child would never see its Ctrl-C (before the CLI
    # installs its handler, which replaces the disposition). A user's Ctrl-C presupposes it is
    # not ignored, so the child starts with the default: a Python handler in this process
    # becomes SIG_DFL in the exec'd child.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        r = subprocess.run([sys.executable, str(script), where], capture_output=True, text=True,
                           timeout=120)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert r.returncode == 130, (r.returncode, r.stderr)
    assert r.stderr.splitlines() == [LINE], r.stderr
    assert r.stdout == ""


def test_the_console_script_and_python_m_use_the_guarded_entry():
    from importlib import metadata

    (script,) = [e for e in metadata.entry_points(group="console_scripts")
                 if e.name == "cno-analysis"]
    assert script.value == "cno_analysis._entry:run"
    main = (Path(__file__).resolve().parents[1] / "cno_analysis" / "__main__.py").read_text()
    assert "from ._entry import run" in main


def test_importing_the_package_imports_nothing_else():
    # the entry's handler must come before any real work: `import cno_analysis` is free
    code = ("import sys; before = set(sys.modules); import cno_analysis; "
            "print(sorted(m for m in set(sys.modules) - before if m.startswith('cno_analysis')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "['cno_analysis']"
