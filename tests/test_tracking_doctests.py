"""The Examples in the tracking and certificate modules run, so they cannot rot (STYLE.md 14)."""

import doctest
import importlib

import pytest

from .doctest_modules import doctest_modules

#: Found, not listed (tests/doctest_modules.py); the rest run in tests/test_api_reference.py.
MODULES = [m for m in doctest_modules()
           if m.startswith(("cno_analysis.tracking.", "cno_analysis.certify.",
                            "cno_analysis.model."))]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    result = doctest.testmod(importlib.import_module(name))
    assert result.failed == 0
    assert result.attempted > 0
