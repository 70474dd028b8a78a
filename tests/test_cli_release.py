"""What a released command-line tool has: --version, a one-line refusal of any unusable input
(deeply nested TOML, an unwritable --out) before the work, no numpy warnings for extreme but
valid values, and a package index that lists its lazily loaded modules."""

from __future__ import annotations

import json
import os
import pkgutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

import cno_analysis
from cno_analysis import cli


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cno_analysis", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_version_is_the_installed_distributions():
    r = run("--version")
    assert r.returncode == 0 and r.stderr == ""
    assert r.stdout.strip() == f"cno-analysis {metadata.version('cno-analysis')}"
    assert cno_analysis.__version__ == metadata.version("cno-analysis")


def test_a_600_deep_nested_array_is_one_line_and_exit_2(tmp_path):
    f = tmp_path / "deep.toml"
    f.write_text("[potential]\nc_a = " + "[" * 600 + "]" * 600 + "\n")
    r = run("check", str(f))
    assert r.returncode == 2 and r.stdout == ""
    (line,) = r.stderr.splitlines()
    assert line.startswith(f"cno-analysis check: {f}: malformed TOML: ") and "nested" in line
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("text", ["[formation]\nalpha1 = 1e-300\n", "[potential]\nc_a = 1e300\n",
                                  "[potential]\nl_r = 5e-324\n"],
                         ids=["alpha1-tiny", "c_a-huge", "l_r-subnormal"])
def test_extreme_valid_values_print_no_runtime_warning(tmp_path, text):
    # 88 lines of "RuntimeWarning: overflow encountered in matmul" and the like before
    f = tmp_path / "x.toml"
    f.write_text(text)
    r = run("check", str(f), "--json")
    assert r.stderr == ""
    out = json.loads(r.stdout)
    assert r.returncode == (0 if out["verdict"] == "pass" else 1)


@pytest.mark.parametrize("text", ["[formation]\nalpha1 = 1e-300\n", "[potential]\nc_a = 1e300\n",
                                  "[potential]\nl_r = 5e-324\n", "[potential]\nc_r = 1e300\n"],
                         ids=["alpha1-tiny", "c_a-huge", "l_r-subnormal", "c_r-huge"])
def test_extreme_valid_values_warn_nowhere_in_the_library(text):
    # silenced at the source (np.errstate around the computations that may overflow, whose
    # non-finite results the analyses judge), not by a filter of the command line's
    import warnings

    from cno_analysis import check, params

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = check.run_check(params.loads(text))
    assert [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)] == []
    assert result.verdict in ("pass", "fail", "inconclusive")


def test_numpy_still_warns_outside_those_computations():
    # nothing switches the warnings off globally (no filter, no np.seterr)
    import numpy as np

    with pytest.warns(RuntimeWarning, match="overflow"):
        np.array([1e300]) * np.array([1e300])


def _unwritable_place(tmp_path) -> Path | None:
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        # root passes os.access and chmod; the kernel's own file systems still refuse
        return Path("/proc/cno-analysis-report") if Path("/proc/self").exists() else None
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    return locked / "report"


def test_report_out_in_an_unwritable_place_is_refused_before_the_work(tmp_path, monkeypatch,
                                                                       capsys):
    out = _unwritable_place(tmp_path)
    if out is None:
        pytest.skip("no unwritable place can be made here (root without /proc)")
    from cno_analysis.report import write

    def no_work(*args, **kwargs):
        raise AssertionError("the report was built before --out was refused")
    monkeypatch.setattr(write, "build_report", no_work)
    assert cli.main(["report", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"cno-analysis report: --out {str(out)!r}: ")
    assert "cannot" in err[0]


def test_report_out_probe_leaves_nothing_behind(tmp_path, monkeypatch):
    from cno_analysis.report import write

    class Done(Exception):
        pass

    def stop(*args, **kwargs):
        raise Done
    monkeypatch.setattr(write, "build_report", stop)
    with pytest.raises(Done):   # the probe passed: the work would start now
        cli.main(["report", "--out", str(tmp_path / "new" / "report")])
    assert list(tmp_path.iterdir()) == []


def test_dir_lists_every_submodule_and_each_loads():
    names = dir(cno_analysis)
    package = Path(cno_analysis.__file__).parent
    submodules = {m.name for m in pkgutil.iter_modules([str(package)])
                  if not m.name.startswith("_")}
    assert submodules <= set(names), submodules - set(names)
    for name in submodules:
        assert getattr(cno_analysis, name).__name__ == f"cno_analysis.{name}"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        cno_analysis.nope


def test_the_package_is_marked_typed():
    assert (Path(cno_analysis.__file__).parent / "py.typed").is_file()
