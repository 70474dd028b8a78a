"""docs/api.md's examples run as doctests: the API page shows what the code does."""

from __future__ import annotations

import doctest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "api.md"


def test_api_page_examples_run():
    result = doctest.testfile(str(DOC), module_relative=False, report=True,
                              optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    # every section of the page has examples (about 60 >>> lines); fewer means a block was
    # lost, e.g. a fence doctest no longer sees
    assert result.attempted >= 50
    assert result.failed == 0


def test_the_api_page_is_linked_from_readme_and_the_interface():
    assert "(docs/api.md)" in (ROOT / "README.md").read_text(encoding="utf-8")
    assert "(api.md)" in (ROOT / "docs" / "interface.md").read_text(encoding="utf-8")


def test_the_api_page_covers_every_public_module():
    text = DOC.read_text(encoding="utf-8")
    for name in ("params", "progress", "check", "pair", "audit", "formation", "tracking",
                 "simulate", "report", "prove", "repair", "sweep", "testing", "schemas"):
        assert f"`cno_analysis.{name}`" in text or f".{name}`" in text, name
