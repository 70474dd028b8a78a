"""The radial profile u(r), u'(r), u''(r) of the pair energy as CasADi-generated C, via ctypes.

:func:`cno_analysis.model.symbolic.radial_profile` is generated to C as it stands (no common
subexpression pass, no re-typed formula), wrapped in a loop over the distances, compiled once
per source hash with :func:`cno_analysis.model.cbuild.build_shared` and loaded with ctypes.
The generated code performs the virtual machine's instructions in the same order with the same
libm ``exp``, and ``-O2`` without ``-ffast-math`` neither reorders nor fuses them, so the values
are the mapped CasADi Function's bit for bit (``tests/test_pair.py`` compares the bits); it is
about 20 times faster on the 4000-point grids of :mod:`cno_analysis.pair`.
"""

from __future__ import annotations

import ctypes
import functools

import casadi as ca
import numpy as np

from . import cbuild
from . import symbolic as sym
from .compiled import CFLAGS, CompilerUnavailable

__all__ = ["generate_source", "load", "CompiledRadial"]

_DRIVER = r"""
CASADI_SYMBOL_EXPORT int cno_radial_batch(long long m, const double* r, const double* theta,
                                          double* u, double* du, double* d2u) {
  const casadi_real* arg[SZ_ARG]; casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW + 1]; casadi_real w[SZ_W + 1];
  for (long long k = 0; k < m; ++k) {
    arg[0] = r + k; arg[1] = theta;
    res[0] = u + k; res[1] = du + k; res[2] = d2u + k;
    if (cno_radial_profile(arg, res, iw, w, 0)) return 1;
  }
  return 0;
}
"""


def generate_source() -> str:
    """C source: the generated ``cno_radial_profile``, its work sizes, then the batch loop."""
    f = sym.radial_profile()
    renamed = ca.Function("cno_radial_profile", f.sx_in(), f.call(f.sx_in()), f.name_in(),
                          f.name_out())
    cg = ca.CodeGenerator("cno_radial_profile.c", {"with_header": False,
                                                   "casadi_int": "long long",
                                                   "casadi_real": "double"})
    cg.add(renamed)
    macros = (f"#define SZ_ARG {renamed.sz_arg()}\n#define SZ_RES {renamed.sz_res()}\n"
              f"#define SZ_IW {renamed.sz_iw()}\n#define SZ_W {renamed.sz_w()}\n")
    return cg.dump() + "\n" + macros + _DRIVER


_dbl = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


class CompiledRadial:
    """numpy front end of the compiled radial profile."""

    def __init__(self, path):
        self.path = path
        self._lib = ctypes.CDLL(str(path))
        self._lib.cno_radial_batch.argtypes = [ctypes.c_longlong, _dbl, _dbl, _dbl, _dbl, _dbl]
        self._lib.cno_radial_batch.restype = ctypes.c_int

    def radial(self, r: np.ndarray, theta: np.ndarray):
        """u, u', u'' (each shaped like ``r``) for the potential vector ``theta`` (4,)."""
        rr = np.asarray(r, dtype=np.float64)
        flat = np.ascontiguousarray(rr.ravel())
        m = flat.size
        u, du, d2u = np.empty(m), np.empty(m), np.empty(m)
        if m and self._lib.cno_radial_batch(m, flat, np.ascontiguousarray(theta,
                                                                          dtype=np.float64),
                                            u, du, d2u):
            raise RuntimeError("cno_radial_profile returned an error")
        return u.reshape(rr.shape), du.reshape(rr.shape), d2u.reshape(rr.shape)


@functools.cache
def load() -> CompiledRadial:
    """Generate, compile (once per source hash, in the per-user cache) and load the library.

    Raises
    ------
    CompilerUnavailable
        No C compiler, or the compilation failed (the compiler's message is quoted).
    """
    source = generate_source()
    return CompiledRadial(cbuild.build_shared(source, cbuild.find_compiler(CompilerUnavailable),
                                              CFLAGS, stem="cno_radial_profile",
                                              error=CompilerUnavailable))
