"""Relay level <-> reported pulse width (SERVO_OUTPUT_RAW): -1/0/+1 <-> 1100/1500/1900 us.

A relay vehicle reports only those three widths; reading one back takes the nearest level.
"""

from __future__ import annotations

import numpy as np

SERVO_NEUTRAL_US = 1500
SERVO_SPAN_US = 400


def level_to_servo_us(level: int) -> int:
    """Relay level -1/0/1 to the reported pulse width 1100/1500/1900 us."""
    return SERVO_NEUTRAL_US + SERVO_SPAN_US * int(level)


def servo_us_to_level(servo_us: int) -> int:
    """Nearest relay level of a pulse width (a relay vehicle reports only 1100/1500/1900)."""
    frac = (servo_us - SERVO_NEUTRAL_US) / SERVO_SPAN_US
    return 1 if frac > 0.5 else -1 if frac < -0.5 else 0


def servo_us_to_level_array(servo_us) -> np.ndarray:
    """servo_us_to_level for an array of pulse widths (float levels -1.0/0.0/1.0)."""
    frac = (np.asarray(servo_us, dtype=float) - SERVO_NEUTRAL_US) / SERVO_SPAN_US
    return np.where(frac > 0.5, 1.0, np.where(frac < -0.5, -1.0, 0.0))
