"""Where the files the commands read beside the package live: ``proofs/`` and ``examples/``.

In a source checkout (an editable install) they are the repository's own directories; a wheel
carries a copy of both under ``cno_analysis/_bundled/`` (made by ``setup.py`` at build time),
so ``prove`` and ``report`` work from any install, not only from a clone.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["proofs_dir", "examples_dir", "BUNDLED"]

_PACKAGE = Path(__file__).resolve().parent
#: The copy of ``proofs/`` and ``examples/`` a wheel ships (absent in a source checkout).
BUNDLED = _PACKAGE / "_bundled"


def _source_checkout() -> Path | None:
    root = _PACKAGE.parent
    # the repository root holds the pyproject.toml this package was built from; a
    # site-packages directory does not
    return root if (root / "pyproject.toml").is_file() and (root / "proofs").is_dir() else None


def _locate(name: str) -> Path:
    root = _source_checkout()
    if root is not None:
        return root / name
    return BUNDLED / name


def proofs_dir() -> Path:
    """The ``proofs/`` directory: claim scripts, ``claims.md`` and the derivations."""
    return _locate("proofs")


def examples_dir() -> Path:
    """The ``examples/`` directory: the scenario files of the paper's figures and others."""
    return _locate("examples")
