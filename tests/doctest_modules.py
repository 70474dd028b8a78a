"""The toolkit's modules that hold runnable Examples, found by reading the package."""

from __future__ import annotations

from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "cno_analysis"


def doctest_modules() -> list[str]:
    """Dotted names of every module whose source has an Example line (``>>>``, not all skipped)."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        examples = [ln for ln in path.read_text(encoding="utf-8").splitlines()
                    if ln.lstrip().startswith(">>> ") and "+SKIP" not in ln]
        if not examples:
            continue
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        names.append(".".join(parts))
    return names
