"""Build hook: a wheel also carries ``proofs/`` and ``examples/`` (cno_analysis/resources.py).

Everything else is declared in pyproject.toml; this file only copies the two directories into
``cno_analysis/_bundled/`` of the build, so a non-editable install can run ``prove`` and a full
``report`` (their claim scripts and the paper's scenario files are not Python modules).
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

BUNDLED_DIRS = ("proofs", "examples")


class BuildPyWithData(build_py):
    def run(self):
        super().run()
        root = Path(__file__).resolve().parent
        target = Path(self.build_lib) / "cno_analysis" / "_bundled"
        for name in BUNDLED_DIRS:
            src = root / name
            if not src.is_dir():   # building from an sdist that lacks them would ship an
                raise FileNotFoundError(f"{src}: needed in the wheel")   # incomplete install
            dst = target / name
            if dst.exists():
                shutil.rmtree(dst)
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithData})
