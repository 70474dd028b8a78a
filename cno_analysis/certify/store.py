"""A disk store of solver *proposals* (SOS and LMI), so a new process need not re-solve.

What is stored is never trusted: a proposal loaded from here is re-checked by
:mod:`cno_analysis.certify.validate` exactly like a fresh solver answer (Gram matrices,
identities, sampled decrease, and the match with the CasADi model), and only that re-check can
make it ``pass``. A proposal that fails it, or that cannot be read, is ignored and the program
is solved again. Keys hash the inputs and the source of the modules that build and check the
programs, so a code change never reuses an old proposal. ``$CNO_ANALYSIS_NO_STORE=1`` turns the
store off.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import tempfile
from pathlib import Path

import numpy as np

from ..model import cbuild

__all__ = ["enabled", "store_dir", "key", "load", "save"]

_SOURCES = ("sos.py", "polynomial.py", "validate.py", "lmi.py", "store.py")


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
    h.update((here.parent / "tracking" / "error_dynamics.py").read_bytes())
    return h.hexdigest()


def key(kind: str, *parts) -> str:
    """A file name for the proposal of ``kind`` with inputs ``parts`` (numbers or arrays)."""
    h = hashlib.sha256(_code_tag().encode())
    for p in parts:
        h.update(np.ascontiguousarray(np.asarray(p, dtype=float)).tobytes()
                 if not isinstance(p, str) else p.encode())
        h.update(b"\0")
    return f"{kind}-{h.hexdigest()[:24]}.pkl"


def load(name: str):
    """The stored proposal, or ``None`` (absent, unreadable, or the store is off)."""
    if not enabled():
        return None
    try:
        with open(store_dir() / name, "rb") as fh:
            return pickle.load(fh)
    except Exception:  # noqa: BLE001 - a bad store entry only means "solve again"
        return None


def save(name: str, proposal) -> None:
    """Write ``proposal`` atomically; failures to write are ignored (the store is optional)."""
    if not enabled():
        return
    try:
        out = store_dir()
        out.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=out, prefix=".tmp-")
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(proposal, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, out / name)
    except OSError:
        pass
