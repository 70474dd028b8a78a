"""Example scripts run in the suite so they cannot rot (STYLE habit 14)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_parameter_effects_quick(capsys):
    rows = _load("parameter_effects").main(["--quick"])
    out = capsys.readouterr().out
    assert len(rows) == 3 and "gamma = 5" in out and "alpha1 = 0.5" in out
    # the certified d for gamma = 5 lies within 10% above W/gamma = 0.2 (issue 5)
    gamma_row = rows[0][1]
    d = float(gamma_row.split("d = ")[1].split()[0])
    assert 0.2 <= d <= 0.22
    assert all(status in ("pass", "converged") for _, _, status in rows)


@pytest.mark.parametrize("path", sorted((ROOT / "examples").glob("*.toml")), ids=lambda p: p.name)
def test_example_files_are_valid(path):
    from cno_analysis import params
    params.load(path)
