"""The CasADi model of the paper (eq. 3, 4, 6, 7, 10) and numpy views of it.

``symbolic`` holds the named :class:`casadi.Function` objects, the single source of every
formula; ``numeric`` evaluates them on numpy arrays.
"""

from . import numeric, symbolic

__all__ = ["numeric", "symbolic"]
