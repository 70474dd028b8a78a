"""The Examples in the tracking and certificate modules run, so they cannot rot (STYLE.md 14)."""

import doctest
import importlib

import pytest

MODULES = [
    "cno_analysis.model.polar",
    "cno_analysis.certify.interval",
    "cno_analysis.certify.problem",
    "cno_analysis.tracking.bounds",
    "cno_analysis.tracking.linear",
    "cno_analysis.tracking.coupled",
    "cno_analysis.tracking.adversary",
    "cno_analysis.tracking.checks",
    "cno_analysis.certify.polynomial",
    "cno_analysis.certify.sos",
    "cno_analysis.certify.lmi",
]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    result = doctest.testmod(importlib.import_module(name))
    assert result.failed == 0
    assert result.attempted > 0
