"""Command line: argument parsing and I/O only (docs/interface.md s. 2-6).

Exit codes: 0 = success / verdict ``pass``; 1 = verdict ``fail`` or ``inconclusive``, or an
output that could not be written (full disk, file-size limit: one line, no traceback);
2 = unusable input (one line on stderr naming the field, the value and the rule; no traceback);
130 = interrupted (Ctrl-C), one line, no traceback.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from typing import Sequence

from . import jsonio
from .errors import CnoError, InputError
from .outdir import check_output_dir

__all__ = ["main", "build_parser"]

EXIT_PASS = 0
EXIT_NOT_PASS = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line and exit code 2 (and takes no
    abbreviated options: ``--js`` is not ``--json``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):  # noqa: D401 - argparse hook
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``cno-analysis`` parser: one sub-parser per command (docs/interface.md s. 2-6)."""
    parser = _Parser(
        prog="cno-analysis",
        description="Formal analysis and verification of the CNO swarm-formation controller "
                    "('Flexible and Scalable Formation for Unicycle Robots').",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"cno-analysis {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    _add_check_parser(sub)
    _add_simulate_parser(sub)
    _add_report_parser(sub)
    _add_repair_parser(sub)
    _add_prove_parser(sub)
    _add_sweep_parser(sub)
    return parser


def _add_check_parser(sub) -> None:
    """``check``: the gate, one verdict."""
    p_check = sub.add_parser(
        "check", help="pre-deployment gate: run every analysis, one verdict",
        description="Run every analysis that applies to the parameter set and give one verdict. "
                    "Exit 0 = pass, 1 = fail or inconclusive, 2 = unusable input.")
    p_check.add_argument("file", nargs="?", metavar="FILE",
                         help="parameter file (TOML); default: the paper's Fig. 5 set")
    p_check.add_argument("--json", action="store_true",
                         help="print exactly one JSON object (schema cno-analysis/check/1)")
    p_check.add_argument("--workers", type=_positive_int, metavar="N", default=None,
                         help="processes for the scenario's seeded runs (default: the "
                              "machine's cores); no number of the output depends on it")
    _add_quiet(p_check)


def _add_simulate_parser(sub) -> None:
    """``simulate``: a scenario run and its output folder."""
    p_sim = sub.add_parser(
        "simulate", help="simulate a scenario file",
        description="Simulate N unicycles under the full controller (eq. 3, 4, 7, 10) and write "
                    "trajectory.npz, summary.json, trajectories.png and spacing.png to DIR. "
                    "Exit 0 = run completed, 1 = the run diverged or failed, 2 = unusable input "
                    "or output directory.")
    p_sim.add_argument("scenario", metavar="SCENARIO", help="scenario file (TOML)")
    p_sim.add_argument("--out", default="sim-out", metavar="DIR",
                       help="output directory (default ./sim-out)")
    p_sim.add_argument("--animate", action="store_true", help="also write trajectories.gif")
    _add_quiet(p_sim)


def _add_report_parser(sub) -> None:
    """``report``: the analysis report of a parameter set."""
    p_report = sub.add_parser(
        "report", help="write the analysis report of a parameter set",
        description="Run every analysis on the parameter set and write report.html "
                    "(self-contained), report.md, report.json (the check object plus everything "
                    "the report shows) and figures/*.png to DIR. Exit 0 = report written (whatever "
                    "its verdict: `check` is the gate), 1 = it could not be written, 2 = unusable "
                    "input or output directory (checked before any work).")
    p_report.add_argument("file", nargs="?", metavar="FILE",
                          help="parameter or scenario file (TOML); default: the paper's Fig. 5 set")
    p_report.add_argument("--out", default="report", metavar="DIR",
                          help="output directory (default ./report), replaced whole: it must be new, "
                               "empty or an earlier report")
    p_report.add_argument("--sweep", metavar="DIR", default=None,
                          help="embed the sweep in DIR (the --out of `cno-analysis sweep`): its "
                               "phase diagrams and counts, as the report's `sweep` section")
    _add_quiet(p_report)


def _add_repair_parser(sub) -> None:
    """``repair``: the nearest parameter set that passes check."""
    p_repair = sub.add_parser(
        "repair", help="the nearest parameter set that passes check",
        description="Search the parameter set closest to FILE (sum of squared log-ratios of the "
                    "free fields) that passes every check, write it as TOML with a comment per "
                    "changed field, print the diff and the distance, and run check on it. "
                    "Exit 0 = the repaired set passes check, 1 = no passing set found (the "
                    "closest candidate is still written, with the checks that fail), 2 = "
                    "unusable input.")
    p_repair.add_argument("file", nargs="?", metavar="FILE",
                          help="parameter file (TOML); default: the paper's Fig. 5 set")
    p_repair.add_argument("--free", metavar="FIELDS",
                          help="comma-separated dotted fields repair may change (default: "
                               "potential.*, formation.alpha1, tracking.k, tracking.gamma)")
    p_repair.add_argument("--fix", metavar="FIELDS",
                          help="comma-separated dotted fields that must not change")
    p_repair.add_argument("--max-d", type=float, metavar="D", dest="max_d",
                          help="also require the certified tracking bound tracking.d <= D")
    p_repair.add_argument("--out", metavar="FILE",
                          help="write the repaired TOML here (default: stdout)")
    p_repair.add_argument("--json", action="store_true",
                          help="print one JSON object (schema cno-analysis/repair/1)")
    _add_quiet(p_repair)


def _add_prove_parser(sub) -> None:
    """``prove``: a verdict on every claim of the paper."""
    p_prove = sub.add_parser(
        "prove", help="derive a verdict on every claim of the paper",
        description="Run every claim script under proofs/ and print one verdict per claim: "
                    "holds, holds-under (condition), refuted (counterexample) or inconclusive. "
                    "Exit 0 when every script ran, 1 otherwise, 2 when there is no proofs/ "
                    "directory.")
    p_prove.add_argument("--json", action="store_true",
                         help="print exactly one JSON object (schema cno-analysis/prove/1)")
    _add_quiet(p_prove)


def _add_quiet(p) -> None:
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no progress on stderr (it is shown only on a terminal anyway)")


def _add_sweep_parser(sub) -> None:
    p = sub.add_parser(
        "sweep", help="run check's analyses over a parameter grid or samples, on Dask",
        description="Run check's analyses on every point of SPEC (a grid of axes or Sobol / "
                    "Latin-hypercube samples) on Dask and write results.parquet, summary.json "
                    "and figures/*.png (phase diagrams) to DIR. Exit 0 = every point has a "
                    "row, 1 = some point could not be stored, 2 = unusable SPEC or option.")
    p.add_argument("spec", metavar="SPEC", help="sweep specification (TOML)")
    p.add_argument("--out", default="sweep-out", metavar="DIR",
                   help="output directory (default ./sweep-out)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of a running Dask scheduler (tcp://host:port); default: an "
                        "embedded LocalCluster")
    p.add_argument("--workers", type=_positive_int, metavar="N",
                   help="LocalCluster: number of worker processes (default: one per CPU); "
                        "with --scheduler: wait until N workers have joined")
    p.add_argument("--resume", action="store_true",
                   help="keep the rows already in DIR/results.parquet, run only the missing "
                        "points")
    _add_quiet(p)


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return n


def _cmd_sweep(args) -> int:
    from .sweep import load as load_spec

    spec = load_spec(args.spec)   # refuse a bad SPEC before Dask starts
    if args.scheduler is not None and not args.scheduler.strip():
        raise InputError("--scheduler: must be an address such as tcp://127.0.0.1:8786, got ''")
    from .sweep.runner import prepare_output, run_sweep

    prepare_output(args.out, args.resume)   # ... and an unusable --out
    result = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                       resume=args.resume,
                       progress=_progress_printer(args))
    s = result.summary
    v = s["verdicts"]
    print(f"{s['done']}/{s['points']} points stored ({s['computed']} computed, {s['resumed']} "
          f"resumed) on {s['scheduler']} with {s['workers']} worker(s) in "
          f"{s['wall_time_s']:.1f} s; pass {v['pass']}, fail {v['fail']}, inconclusive "
          f"{v['inconclusive']}; wrote {args.out}/results.parquet, summary.json and "
          f"{len(result.figures)} figures")
    if s.get("stopped"):
        print(f"cno-analysis sweep: the cluster stopped: {s['stopped']}", file=sys.stderr)
    return EXIT_PASS if result.complete else EXIT_NOT_PASS


def _cmd_check(args) -> int:
    from . import params as params_mod

    params = params_mod.load(args.file)  # refuse bad input before the heavy imports
    params_mod.hold_steps(params)        # check simulates the scenario too
    from .check import run_check
    from .status import PASS

    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    result = run_check(params, progress=_progress_printer(args), workers=workers)
    if args.json:
        print(jsonio.dumps(result.to_dict()))
    else:
        print(format_check_table(result))
    return EXIT_PASS if result.verdict == PASS else EXIT_NOT_PASS


def format_check_table(result) -> str:
    """Human-readable table of a :class:`~cno_analysis.check.CheckResult`."""
    width = max([len(c.name) for c in result.checks] + [5])
    lines = [f"{'check'.ljust(width)}  {'status'.ljust(12)}  detail"]
    lines.append("-" * (width + 16 + 40))
    for c in result.checks:
        lines.append(f"{c.name.ljust(width)}  {c.status.ljust(12)}  {c.detail}")
    lines.append("")
    lines.append(f"verdict: {result.verdict}")
    return "\n".join(lines)


def _cmd_simulate(args) -> int:
    from . import params as params_mod

    params = params_mod.load(args.scenario)  # refuse bad input before the heavy imports
    params_mod.hold_steps(params)
    check_output_dir(args.out, kind="simulate")  # ... and an unusable --out before the run
    from .scenario import step_stability
    from .outdir import OutputLock
    from .report import write_outputs
    from .simulate import simulate

    # locked before the run, so that a concurrent run into the same folder is refused at once
    with OutputLock(args.out) as lock:
        result = simulate(params, progress=_progress_printer(args))
        step_stability.attach(result)  # the step-size diagnostic runs the analyses' code
        write_outputs(result, args.out, animate=args.animate, lock=lock)
    s = result.summary

    def fmt(x):  # pair metrics are null for a single robot
        return "n/a" if x is None else f"{x:.4g}"

    print(f"{s['n_robots']} robots, {s['steps']} steps in {s['wall_time_s']:.2f} s; "
          f"min distance {fmt(s['min_distance'])}, final min spacing "
          f"{fmt(s['final_min_spacing'])}, max final tracking error "
          f"{fmt(s['max_tracking_error_final'])}, collisions {s['collisions']}, obstacle "
          f"intrusions {s['obstacle_intrusions']}; wrote {args.out}/")
    for warning in result.warnings:
        print(f"cno-analysis simulate: warning: {warning}", file=sys.stderr)
    if result.status != "ok":
        print(f"simulation stopped early: {result.message}", file=sys.stderr)
        return EXIT_NOT_PASS
    return EXIT_PASS


def _progress_printer(args=None):
    """The commands' ``progress``: lines on stderr when it is a terminal and ``--quiet`` is not
    given, else ``None`` (silent); see :func:`cno_analysis.progress.to_stderr`."""
    from .progress import to_stderr

    return to_stderr(quiet=getattr(args, "quiet", False))


def _cmd_report(args) -> int:
    from . import params as params_mod

    params = params_mod.load(args.file)  # refuse bad input before the heavy imports
    params_mod.hold_steps(params)        # the report simulates the scenario
    out = check_output_dir(args.out, kind="report", inputs=[args.file] if args.file else [])
    _refuse_unwritable(out)   # before the work: the report is written at the end
    if args.sweep is not None:
        from .report.sweep_section import check_sweep_dir

        check_sweep_dir(args.sweep)   # a bad DIR is refused before the analyses
    from .report.write import build_report
    from .status import PASS

    report = build_report(params, args.out, progress=_progress_printer(args),
                          source=args.file, sweep=args.sweep)
    failing = [c for c in report.check.checks if c.status != PASS]
    print(f"verdict: {report.check.verdict} ({len(report.check.checks)} checks, "
          f"{len(failing)} not passing); wrote {args.out}/report.html, report.md, report.json "
          f"and {len(report.figures)} figures")
    return EXIT_PASS


def _refuse_unwritable(out) -> None:
    """Create and remove a directory where ``report`` will write, so a place the OS refuses
    (``/proc``, ``/sys``, a read-only file system, which ``os.access`` lets root pass) is
    refused at once rather than after the analyses."""
    import tempfile
    from pathlib import Path

    parent = Path(out).parent   # the report is written beside it, then renamed over it
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:
        tempfile.TemporaryDirectory(prefix=".cno-analysis-probe.", dir=parent).cleanup()
    except OSError as exc:
        raise InputError(f"--out {str(out)!r}: cannot write in {str(parent)!r} "
                         f"({exc.strerror or exc})") from None


def _cmd_prove(args) -> int:
    from . import prove

    result = prove.run_all(progress=_progress_printer(args))
    if args.json:
        print(jsonio.dumps(result.to_dict()))
    else:
        print(prove.format_table(result))
    return EXIT_PASS if result.all_ran else EXIT_NOT_PASS


def _cmd_repair(args) -> int:
    from . import params as params_mod

    params = params_mod.load(args.file)  # refuse bad input before the heavy imports
    params_mod.hold_steps(params)        # repair's check simulates the scenario
    from .repair.cli_output import run_repair_command

    return run_repair_command(params, args, _progress_printer(args))


_COMMANDS = {"check": _cmd_check, "simulate": _cmd_simulate, "report": _cmd_report,
             "prove": _cmd_prove, "repair": _cmd_repair, "sweep": _cmd_sweep}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cno-analysis`` console script; returns the exit code."""
    import signal
    import threading

    from . import interrupt

    parser = build_parser()
    args = parser.parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if main_thread else None
    if main_thread:
        interrupt.install()
    try:
        code = _COMMANDS[args.command](args)
        if interrupt.requested():   # a library swallowed the KeyboardInterrupt and went on
            interrupt.announce(f"cno-analysis {args.command}: interrupted after its outputs "
                               "were written whole")
            interrupt.forget_unhandled_mark()
            return EXIT_INTERRUPTED
        try:
            sys.stdout.flush()  # a full stdout (`check > /dev/full`) fails here, not at exit
        except OSError as exc:
            if exc.errno not in _WRITE_ERRNOS:
                raise
            exc.filename = exc.filename or "standard output"
            return _cannot_write(args.command, exc)
        return code
    except InputError as exc:
        print(f"cno-analysis {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CnoError as exc:
        if interrupt.requested():
            return _interrupted(args.command)
        print(f"cno-analysis {args.command}: {exc}", file=sys.stderr)
        return EXIT_NOT_PASS
    except KeyboardInterrupt:
        return _interrupted(args.command)
    except OSError as exc:
        if exc.errno not in _WRITE_ERRNOS:
            raise
        return _cannot_write(args.command, exc)
    except Exception:
        # a library may have turned Ctrl-C into another exception (CasADi, ctypes)
        if interrupt.requested():
            return _interrupted(args.command)
        raise
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, previous)
            interrupt.restore_output()


#: Write failures that are the environment's, not a bug: one line and exit 1.
_WRITE_ERRNOS = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EIO}


def _cannot_write(command: str, exc: OSError) -> int:
    """A full disk, a file-size limit (``ulimit -f``), a read-only or broken output: one line
    on stderr, exit 1; stdout is pointed at /dev/null so the interpreter's own final flush
    does not fail again with a traceback."""
    where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass
    try:
        print(f"cno-analysis {command}: cannot write the output: {exc.strerror or exc}{where}",
              file=sys.stderr)
    except OSError:
        pass
    return EXIT_NOT_PASS


def _interrupted(command: str) -> int:
    """Ctrl-C: one line, exit 130 (128 + SIGINT); outputs are whole or absent (atomic writes)."""
    from . import interrupt

    interrupt.announce(f"cno-analysis {command}: interrupted; nothing more was written")
    interrupt.forget_unhandled_mark()   # else `python -m` exits by SIGINT (-2), not 130
    return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
