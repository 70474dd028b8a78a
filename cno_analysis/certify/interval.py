"""Rigorous positivity of a function of one real variable on an interval (outward-rounded
interval arithmetic, python-flint's ``arb``).

:func:`prove_positive` covers [lo, hi] with closed boxes and, on each box I with a float point
m in it, encloses g over I by the better of

- the natural extension g(I) (every operation on ``arb`` balls rounds outward), and
- the mean-value form g(m) + g'(I) (I - m), where g'(I) is the first Taylor coefficient of g
  evaluated on the ball I as a truncated power series (``arb_series``), which encloses every
  derivative value on I.

A box whose enclosure lies strictly above 0 is proved; others are bisected down to
``min_width``. When every box is proved, g > 0 holds at every real point of [lo, hi]: a
theorem about real numbers, not a floating-point observation. The functions passed in must be
written with the operations of ``arb`` / ``arb_series`` only (+, -, *, /, ``.sin()``,
``.cos()``), so the same code runs on balls and on series.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

from flint import arb, arb_series, ctx

__all__ = ["PRECISION_BITS", "CoverResult", "prove_positive", "upper_bound", "ball"]

#: Working precision of the balls (the polynomials involved lose a few digits to cancellation;
#: 106 bits leave ~20 digits for them).
PRECISION_BITS = 106


@dataclass(frozen=True)
class CoverResult:
    """Outcome of :func:`prove_positive`.

    ``holds`` is True only when every box of the cover was proved. ``lower`` is a float at or
    below the smallest proved enclosure (a certified lower bound of g on [lo, hi] when
    ``holds``); ``worst`` the box (lo, hi) where the search failed or the tightest box;
    ``boxes`` the number of boxes examined.
    """

    name: str
    holds: bool
    lower: float
    worst: tuple
    boxes: int
    seconds: float
    message: str

    def to_dict(self) -> dict:
        return {"name": self.name, "holds": self.holds, "lower": self.lower,
                "worst_box": list(self.worst), "boxes": self.boxes, "seconds": self.seconds,
                "message": self.message}


def ball(lo: float, hi: float) -> arb:
    """The smallest ``arb`` ball containing [lo, hi] (endpoints exact floats)."""
    return arb(lo).union(arb(hi))


def _lower_float(x: arb) -> float:
    """A float <= every point of the ball ``x`` (rounded down)."""
    v = float(x.lower())
    return math.nextafter(v, -math.inf)


def _enclose(g: Callable, a: float, b: float) -> arb:
    I = ball(a, b)
    m = 0.5 * (a + b)
    if not (a <= m <= b):
        m = a
    ser = g(arb_series([I, 1], prec=2))
    co = ser.coeffs()
    natural = co[0] if co else arb(0)
    dg = co[1] if len(co) > 1 else arb(0)
    mv = g(arb(m)) + dg * (I - arb(m))
    # both contain g(I); their intersection is tighter and still contains it
    try:
        return natural.intersection(mv)
    except ValueError:  # disjoint would mean an arithmetic bug: keep the wider, stay sound
        return natural.union(mv)


def prove_positive(g: Callable, lo: float, hi: float, *, name: str = "g",
                   min_width: float = 1e-7, max_boxes: int = 200_000,
                   initial_boxes: int = 64) -> CoverResult:
    """Prove g(x) > 0 for every real x in [lo, hi] (see the module docstring).

    Parameters
    ----------
    g : callable
        Maps an ``arb`` or ``arb_series`` to the same type.
    lo, hi : float
        The interval (floats, lo < hi); to cover an irrational end such as pi pass a float
        beyond it (``math.nextafter(math.pi, 4)``).
    min_width, max_boxes : float, int
        The search gives up (``holds`` False) on a box narrower than ``min_width`` or after
        ``max_boxes`` boxes.

    Examples
    --------
    >>> r = prove_positive(lambda x: x.cos() + 1.5, 0.0, 4.0)
    >>> r.holds, r.lower > 0.49
    (True, True)
    >>> prove_positive(lambda x: x.cos(), 0.0, 2.0).holds      # cos(pi/2) = 0
    False
    """
    t0 = time.perf_counter()
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"`lo`, `hi` must be finite with lo < hi, got {lo!r}, {hi!r}")
    old = ctx.prec
    ctx.prec = PRECISION_BITS
    try:
        edges = [lo + (hi - lo) * i / initial_boxes for i in range(initial_boxes)] + [hi]
        stack = [(edges[i], edges[i + 1]) for i in range(initial_boxes - 1, -1, -1)]
        boxes = 0
        lower = math.inf
        worst = (lo, hi)
        while stack:
            a, b = stack.pop()
            boxes += 1
            enc = _enclose(g, a, b)
            if enc > 0:
                lb = _lower_float(enc)
                if lb < lower:
                    lower, worst = lb, (a, b)
                continue
            m = 0.5 * (a + b)
            if not (a < m < b):
                m = a
            at_m = g(arb(m))
            if at_m < 0:   # a counterexample: g(m) is certainly negative
                return CoverResult(name, False, _lower_float(at_m), (m, m), boxes,
                                   time.perf_counter() - t0,
                                   f"{name} > 0 fails at {m!r} (value {at_m.str(5, radius=True)})")
            if b - a < min_width or not (a < m < b) or boxes >= max_boxes:
                return CoverResult(name, False, _lower_float(enc) if enc.is_finite() else
                                   -math.inf, (a, b), boxes, time.perf_counter() - t0,
                                   f"{name} > 0 not proved on [{a!r}, {b!r}] (enclosure "
                                   f"{enc.str(5, radius=True)}; {boxes} boxes)")
            stack.append((m, b))
            stack.append((a, m))
        lower = max(lower, 0.0) if lower == math.inf else lower
        return CoverResult(name, True, lower, worst, boxes, time.perf_counter() - t0,
                           f"{name} >= {lower:.4g} > 0 on [{lo:.6g}, {hi:.6g}] ({boxes} boxes)")
    finally:
        ctx.prec = old


def upper_bound(g: Callable, lo: float, hi: float, *, min_width: float = 1e-3) -> float:
    """A float at or above g on [lo, hi] (natural/mean-value enclosures on a uniform cover)."""
    old = ctx.prec
    ctx.prec = PRECISION_BITS
    try:
        n = max(1, int(math.ceil((hi - lo) / min_width)))
        best = -math.inf
        for i in range(n):
            a = lo + (hi - lo) * i / n
            b = hi if i == n - 1 else lo + (hi - lo) * (i + 1) / n
            u = float(_enclose(g, a, b).upper())
            best = max(best, math.nextafter(u, math.inf))
        return best
    finally:
        ctx.prec = old
