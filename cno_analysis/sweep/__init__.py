"""``cno-analysis sweep``: ``check`` over a parameter grid or quasi-random samples, on Dask.

Public index (CONTRACT.md s. 5); the work lives in the modules:

- :mod:`.spec`: the SPEC file, validated with field-named errors;
- :mod:`.points`: grid and Sobol / Latin-hypercube points, and their resume keys;
- :mod:`.task`: one point = ``check``'s own providers on one parameter set = one row;
- :mod:`.store`: results.parquet and the journal of finished rows;
- :mod:`.runner`: the Dask driver (embedded LocalCluster or a scheduler address);
- :mod:`.figures`: phase diagrams from results.parquet alone.
"""

from .points import Point, code_version, generate_points
from .spec import ANALYSES, DEFAULT_ANALYSES, SweepSpec, load, loads

__all__ = ["ANALYSES", "DEFAULT_ANALYSES", "SweepSpec", "load", "loads", "Point",
           "generate_points", "code_version", "run_sweep"]


def run_sweep(*args, **kwargs):
    """See :func:`cno_analysis.sweep.runner.run_sweep` (imported lazily: it loads Dask)."""
    from .runner import run_sweep as _run

    return _run(*args, **kwargs)
