"""A number read from a file, as every validator of the project takes it.

TOML and JSON hold integers of any length (a TOML file may hold a 400-digit one, which no
float can), NaN and infinities; a bool is an int to Python but not a number to a user.
"""

from __future__ import annotations

import math


def finite_float(value) -> float | None:
    """value as a float when it is a finite real number, else None (a bool, a string, NaN,
    an infinity, an integer too large for a float)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def shown(value) -> str:
    """A value for a one-line message: short as it is, a long integer by its size."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**21:
        return f"an integer of {int(abs(value).bit_length() * math.log10(2)) + 1} digits"
    text = repr(value)
    return text if len(text) <= 40 else text[:36] + "..."
