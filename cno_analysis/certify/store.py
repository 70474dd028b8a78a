"""A disk store of solver *proposals* (tracking certificates and LMI ellipsoids), so a new
process need not solve again.

Entries are plain JSON (numbers, strings, lists): nothing in the store can run code when it is
read. An entry records the exact inputs it was solved for beside its data; :func:`load` returns
the data only when those inputs equal the caller's, and the caller then proves the data again
(:func:`cno_analysis.certify.verify.prove` for certificates, the LMI re-check for ellipsoids)
exactly like a fresh solver answer. A proposal that fails, or that cannot be read, is ignored
and the program is solved again. Keys hash the inputs and the source of the modules that build
and check the programs, so a code change never reuses an old proposal.
``$CNO_ANALYSIS_NO_STORE=1`` turns the store off.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
from pathlib import Path

from ..fileio import write_atomic
from ..model import cbuild

__all__ = ["enabled", "store_dir", "key", "load", "save"]

_SOURCES = ("sos.py", "polynomial.py", "sos_program.py", "golden.py", "verify.py", "interval.py",
            "envelope.py", "cosine_lp.py", "attempts.py", "problem.py", "validate.py", "lmi.py",
            "store.py")


def enabled() -> bool:
    return os.environ.get("CNO_ANALYSIS_NO_STORE", "") not in ("1", "true", "yes")


def store_dir() -> Path:
    return cbuild.cache_dir() / "proposals"


@functools.cache
def _code_tag() -> str:
    here = Path(__file__).parent
    h = hashlib.sha256()
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    h.update((here.parent / "model" / "polar.py").read_bytes())
    return h.hexdigest()


def _canonical(inputs) -> str:
    return json.dumps(inputs, sort_keys=True, allow_nan=False, separators=(",", ":"))


def key(kind: str, inputs: dict) -> str:
    """A file name for the proposal of ``kind`` solved for ``inputs`` (JSON-able, finite)."""
    h = hashlib.sha256(_code_tag().encode())
    h.update(kind.encode() + b"\0" + _canonical(inputs).encode())
    return f"{kind}-{h.hexdigest()[:32]}.json"


def _finite_json(x) -> bool:
    if isinstance(x, float):
        return math.isfinite(x)
    if isinstance(x, (list, tuple)):
        return all(_finite_json(v) for v in x)
    if isinstance(x, dict):
        return all(isinstance(k, str) and _finite_json(v) for k, v in x.items())
    return x is None or isinstance(x, (str, int, bool))


def load(kind: str, inputs: dict):
    """The stored data for exactly these inputs, or ``None`` (absent, unreadable, for other
    inputs, or the store is off)."""
    if not enabled():
        return None
    try:
        with open(store_dir() / key(kind, inputs), encoding="utf-8") as fh:
            entry = json.load(fh)
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None
    if (not isinstance(entry, dict) or entry.get("kind") != kind
            or entry.get("inputs") != json.loads(_canonical(inputs))
            or not _finite_json(entry.get("data"))):
        return None
    return entry["data"]


def save(kind: str, inputs: dict, data) -> None:
    """Write the entry atomically; failures to write are ignored (the store is optional)."""
    if not enabled():
        return
    try:
        out = store_dir()
        out.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"kind": kind, "inputs": inputs, "data": data}, allow_nan=False)
        write_atomic(out / key(kind, inputs), text)
    except (OSError, ValueError, TypeError):
        pass
