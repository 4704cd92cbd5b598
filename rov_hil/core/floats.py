"""Python's float rules, for code that runs as Python and compiled alike (rov_hil.core.jit).

A law that runs on Python floats for one vehicle and compiled for many must round alike in
both, or one vehicle of a batch drifts from the same vehicle flown alone. Python's float
arithmetic is IEEE and numba compiles it to the same instructions (min and max included,
ties and signed zeros alike), with these exceptions:

- math.hypot is CPython's own correctly rounded algorithm, not the C library's; hypot() is it.
- x ** 2 and x ** 0.5 are C's pow() in Python, which is not always x * x or the square
  root, and compiled they are the product and the root: write those (math.sqrt, x * x), or
  a float exponent such as ** 4.0, which compiled code leaves to pow().
"""

from __future__ import annotations

import math

from rov_hil.core.jit import jitable

_DBL_MIN = 2.2250738585072014e-308


@jitable
def wrap(angle_rad):
    """Wrap to [-pi, pi) (Python's float modulo)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@jitable
def _two_product(a, b):
    """a * b as hi + lo exactly (Dekker's product, Veltkamp's split: no fma needed)."""
    p = a * b
    c = 134217729.0 * a  # 2**27 + 1
    ah = c - (c - a)
    al = a - ah
    c = 134217729.0 * b
    bh = c - (c - b)
    bl = b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


@jitable
def hypot(x, y):
    """math.hypot(x, y) as CPython computes it (Modules/mathmodule.c, vector_norm): exact
    squares, compensated summation, a corrected square root."""
    x, y = abs(x), abs(y)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if x != x or y != y:
        return math.nan
    top = x if x > y else y
    if top == 0.0:
        return top
    tiny = 1.0
    if top < _DBL_MIN:  # subnormal: scaled up first (ldexp below would overflow)
        x, y, top, tiny = x / _DBL_MIN, y / _DBL_MIN, top / _DBL_MIN, _DBL_MIN
    scale = math.ldexp(1.0, -math.frexp(top)[1])
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x, y):
        hi, lo = _two_product(v * scale, v * scale)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_product(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return tiny * (h / scale)


__all__ = ["hypot", "wrap"]
