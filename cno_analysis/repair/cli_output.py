"""``cno-analysis repair``'s I/O: options to :func:`~.search.repair`, the TOML, the diff, the
JSON object (docs/interface.md s. 8). Kept out of cli.py so that file only parses and dispatches."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..errors import InputError, ParameterError
from ..fileio import write_atomic
from ..jsonio import dumps
from ..status import PASS
from .search import repair
from .toml_out import repaired_toml

__all__ = ["run_repair_command", "format_diff"]


def format_diff(result) -> str:
    """``field: old -> new (x ratio)`` per changed field, then the distance."""
    lines = []
    for name, (old, new) in result.changes.items():
        if isinstance(old, list):
            lines.append(f"{name}: {old} -> {[round(x, 6) for x in new]}")
        else:
            lines.append(f"{name}: {old:.6g} -> {new:.6g} (x {new / old:.4g})")
    if not lines:
        lines.append("(no field changed)")
    lines.append(f"distance (sum of squared log-ratios): {result.distance:.6g}")
    return "\n".join(lines)


def _not_a_directory(directory: Path) -> str:
    """Why the folder of an --out file cannot hold it."""
    if directory.exists():
        return f"{str(directory)!r} is not a directory (the file's folder must be one)"
    return f"no such directory {str(directory)!r}"


def _write_out(path: str, text: str) -> None:
    """Write the repaired TOML to ``--out`` atomically, with the umask's mode."""
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():   # checked again: the folder may have gone during the search
        raise InputError(f"--out: {_not_a_directory(directory)}")
    write_atomic(target, text)


def run_repair_command(params, args, progress) -> int:
    """Run ``repair`` for parsed CLI ``args``; return the exit code (0 pass, 1 not found)."""
    if args.max_d is not None and not (math.isfinite(args.max_d) and args.max_d > 0):
        raise ParameterError("--max-d", args.max_d, "must be a finite number > 0")
    if args.out is not None:
        out_dir = Path(args.out).parent
        if str(out_dir) and not Path(out_dir).is_dir():
            raise InputError(f"--out: {_not_a_directory(out_dir)}")
        if Path(args.out).is_dir():
            raise InputError(f"--out: {args.out!r} is a directory, expected a file name")
    result = repair(params, free=args.free, fix=args.fix, max_d=args.max_d, progress=progress)
    header = [f"repaired by cno-analysis repair from {args.file or 'the default (Fig. 5) set'}",
              f"distance {result.distance:.6g}; check verdict: {result.check.verdict}"]
    if not result.found:
        header.append("NOT A PASSING SET: the closest candidate found; " + result.reason)
    text = repaired_toml(result.params, result.changes, header)
    failing = [c.name for c in result.check.checks if c.status != PASS]
    if args.out is not None:
        _write_out(args.out, text)
    if args.json:
        # stdout holds exactly one object; without --out the set is its "params" key
        print(dumps(result.to_dict()))
    else:
        if args.out is None:
            sys.stdout.write(text)
        print(format_diff(result), file=sys.stderr if args.out is None else sys.stdout)
        summary = (f"check of the repaired set: {result.check.verdict} "
                   f"({result.check_calls} check runs, {result.scenario_runs} scenario screens, "
                   f"{result.seconds:.1f} s)")
        if not result.found:
            summary += (f"; no passing set found: {result.reason}; still failing: "
                        f"{', '.join(failing) or 'none'}")
        print(summary, file=sys.stderr if args.out is None else sys.stdout)
    return 0 if result.found else 1

