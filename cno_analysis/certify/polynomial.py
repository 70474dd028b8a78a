"""Sparse polynomials: the algebra the SOS programs (:mod:`.sos_program`) are written in.

A numeric polynomial is a dict ``{exponent tuple: float}``. A *linear* polynomial (coefficients
affine in the decision variables) is a dict ``{exponent tuple: {key: float}}`` where ``key`` is a
decision-variable key (``("f", i)`` a free scalar, ``("g", j, a, b)`` entry (a, b) of Gram
matrix j) or ``ONE`` for the constant part.
"""

from __future__ import annotations

import functools
import itertools
import operator
from collections import defaultdict

import numpy as np

__all__ = [
    "ONE",
    "monomials",
    "padd",
    "pscale",
    "pmul",
    "pderiv",
    "peval",
    "lin_mul",
    "lin_add",
    "lin_scale",
    "lin_deriv",
    "lin_const",
    "lin_value",
    "addexp",
]

ONE = "1"


def monomials(nvars: int, degree: int, among: tuple[int, ...] | None = None,
              max_exp: dict[int, int] | None = None) -> list[tuple[int, ...]]:
    """All exponent tuples of total degree <= ``degree`` in the variables ``among`` (others 0),
    with optional per-variable caps ``max_exp`` {index: cap}; sorted by degree."""
    among = tuple(range(nvars)) if among is None else tuple(among)
    caps = tuple(sorted((max_exp or {}).items()))
    return list(_monomials(nvars, degree, among, caps))


@functools.lru_cache(maxsize=256)
def _monomials(nvars: int, degree: int, among: tuple, caps: tuple) -> tuple:
    # cached: the builders ask for the same bases at every rate of a search
    out = []
    for exps in itertools.product(range(degree + 1), repeat=len(among)):
        if sum(exps) > degree:
            continue
        full = [0] * nvars
        for i, e in zip(among, exps):
            full[i] = e
        if any(full[i] > cap for i, cap in caps):
            continue
        out.append(tuple(full))
    return tuple(sorted(set(out), key=lambda e: (sum(e), e)))


def addexp(a, b):
    """The exponent of the product of the monomials ``a`` and ``b``."""
    return tuple(map(operator.add, a, b))


# ----------------------------------------------------------------------------- numeric polys


def padd(*polys: dict) -> dict:
    out: dict = defaultdict(float)
    for p in polys:
        for m, c in p.items():
            out[m] += c
    return dict(out)


def pscale(p: dict, a: float) -> dict:
    return {m: a * c for m, c in p.items()}


def pmul(p: dict, q: dict) -> dict:
    out: dict = defaultdict(float)
    for m1, c1 in p.items():
        for m2, c2 in q.items():
            out[addexp(m1, m2)] += c1 * c2
    return dict(out)


def pderiv(p: dict, i: int) -> dict:
    """d p / d x_i."""
    out: dict = defaultdict(float)
    for m, c in p.items():
        if m[i] > 0:
            mm = list(m)
            mm[i] -= 1
            out[tuple(mm)] += c * m[i]
    return dict(out)


def peval(p: dict, X: np.ndarray) -> np.ndarray:
    """Evaluate at the rows of ``X`` (shape (M, nvars))."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    out = np.zeros(X.shape[0])
    for m, c in p.items():
        term = np.full(X.shape[0], c)
        for i, e in enumerate(m):
            if e:
                term = term * X[:, i] ** e
        out += term
    return out


# ----------------------------------------------------------------------------- linear polys


def lin_const(p: dict) -> dict:
    """A numeric polynomial as a linear polynomial (no decision variables)."""
    return {m: {ONE: c} for m, c in p.items()}


def lin_add(*lins: dict) -> dict:
    out: dict = {}
    for L in lins:
        for m, row in L.items():
            acc = out.setdefault(m, {})
            for k, v in row.items():
                acc[k] = acc.get(k, 0.0) + v
    return out


def lin_scale(L: dict, a: float) -> dict:
    return {m: {k: a * v for k, v in r.items()} for m, r in L.items()}


def lin_mul(L: dict, p: dict) -> dict:
    """(linear polynomial) x (numeric polynomial)."""
    out: dict = {}
    for m1, row in L.items():
        for m2, c in p.items():
            acc = out.setdefault(addexp(m1, m2), {})
            for k, v in row.items():
                acc[k] = acc.get(k, 0.0) + v * c
    return out


def lin_deriv(L: dict, i: int) -> dict:
    out: dict = defaultdict(lambda: defaultdict(float))
    for m, row in L.items():
        if m[i] > 0:
            mm = list(m)
            mm[i] -= 1
            for k, v in row.items():
                out[tuple(mm)][k] += v * m[i]
    return {m: dict(r) for m, r in out.items()}


def lin_value(L: dict, values: dict) -> dict:
    """Substitute decision values ``{key: float}`` (``ONE`` is 1)."""
    out = {}
    for m, row in L.items():
        out[m] = sum(v * (1.0 if k == ONE else values[k]) for k, v in row.items())
    return out
