"""Building C code generated from the CasADi model: compiler discovery, cache, atomic build.

Shared by :mod:`cno_analysis.model.compiled` (formation pair terms) and
:mod:`cno_analysis.simulate.compiled` (simulator kernels). A library is built once per hash of
(source, compiler, flags, libraries, platform) into the per-user cache directory, written
under a temporary name and renamed into place, so concurrent builders cannot see half a file.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["cache_dir", "find_compiler", "build_shared"]


def cache_dir() -> Path:
    """Per-user cache directory: ``$CNO_ANALYSIS_CACHE``, else ``$XDG_CACHE_HOME/cno-analysis``
    or ``~/.cache/cno-analysis``."""
    env = os.environ.get("CNO_ANALYSIS_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "cno-analysis"


def find_compiler(error: type[Exception], hint: str = "") -> str:
    """``$CC`` if set, else the first of cc, gcc, clang on PATH; raises ``error`` otherwise.

    ``hint`` is appended to the message (what the caller can do without a compiler).
    """
    suffix = f"; {hint}" if hint else ""
    cc = os.environ.get("CC")
    if cc:
        found = shutil.which(cc)
        if not found:
            raise error(f"$CC = {cc!r} is not an executable on PATH{suffix}")
        return found
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found:
            return found
    raise error(f"no C compiler found (looked for $CC, cc, gcc, clang){suffix}")


def build_shared(source: str, compiler: str, flags: tuple[str, ...], *, stem: str,
                 error: type[Exception], libs: tuple[str, ...] = ()) -> Path:
    """Compile ``source`` into ``<cache>/<stem>_<hash>.so`` (once) and return its path.

    Raises ``error`` with the compiler's messages when the build fails.
    """
    key = hashlib.sha256("\0".join([source, compiler, *flags, *libs, platform.machine(),
                                    platform.system()]).encode()).hexdigest()[:20]
    out_dir = cache_dir()
    lib = out_dir / f"{stem}_{key}.so"
    if lib.exists():
        return lib
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir, prefix=".build-") as tmp:
        src = Path(tmp) / f"{stem}.c"
        src.write_text(source, encoding="utf-8")
        tmp_lib = Path(tmp) / lib.name
        proc = subprocess.run([compiler, *flags, "-o", str(tmp_lib), str(src), *libs, "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise error(f"compiling {stem} with {compiler} failed (exit {proc.returncode}):\n"
                        f"{proc.stderr.strip()[:2000]}")
        os.replace(tmp_lib, lib)  # atomic: concurrent builders produce the same file
    return lib
