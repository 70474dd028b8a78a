"""Re-export of :mod:`cno_analysis._blas` (the BLAS thread limit is shared by the formation
solver and the model's polynomial fit)."""

from .._blas import default_threads, limited  # noqa: F401

__all__ = ["limited", "default_threads"]
