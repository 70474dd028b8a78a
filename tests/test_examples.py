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


DEFAULT_K = 5.0   # params.DEFAULT.tracking.k


def test_parameter_effects_quick(capsys):
    rows = _load("parameter_effects").main(["--quick"])
    out = capsys.readouterr().out
    assert len(rows) == 3 and "gamma = 5" in out and "alpha1 = 0.5" in out
    # the certified d for the first gamma lies within 10% above the exact pass-through worst
    # case (an ODE integration, tracking.bounds)
    from cno_analysis.tracking.bounds import passthrough_worst_case

    gamma = float(rows[0][0].split("= ")[1])
    worst = passthrough_worst_case(DEFAULT_K, gamma, 1.0)[0]
    d = float(rows[0][1].split("d = ")[1].split()[0])
    assert worst * (1 - 5e-4) <= d <= 1.1 * worst      # d printed to 4 digits
    assert all(status in ("pass", "converged") for _, _, status in rows)


@pytest.mark.parametrize("path", sorted(p for p in (ROOT / "examples").glob("*.toml")
                                         if not p.name.startswith("sweep_")),
                         ids=lambda p: p.name)
def test_example_files_are_valid(path):
    from cno_analysis import params
    params.load(path)
