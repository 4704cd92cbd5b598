"""The bilge-pump thrust law (the paper's Section 4.3), on floats and on arrays.

T = k * sign(V) * max(|V| - V0, 0), times the reverse ratio when V < 0. Pure: the model's
ThrustLaw and the recorder's thrust arrows both evaluate it here, so they cannot drift.
"""

from __future__ import annotations

import numpy as np

from rov_hil.core.jit import jitable


@jitable
def thrust_N(voltage_V: float, k_N_per_V: float, deadband_V: float, reverse_ratio: float = 1.0,
             gain: float = 1.0) -> float:
    """Thrust [N] of one thruster at a terminal voltage [V] (Python floats)."""
    excess = abs(voltage_V) - deadband_V
    if excess <= 0.0:
        return 0.0
    if voltage_V > 0:
        return gain * k_N_per_V * excess
    return -gain * k_N_per_V * excess * reverse_ratio


def thrust_N_array(voltages_V, k_N_per_V: float, deadband_V: float, reverse_ratio: float = 1.0,
                   gains=1.0) -> np.ndarray:
    """thrust_N for arrays; gains broadcast over the last axis (one per thruster)."""
    volts = np.asarray(voltages_V, dtype=float)
    excess = np.maximum(np.abs(volts) - deadband_V, 0.0)
    thrust = np.sign(volts) * k_N_per_V * excess * np.asarray(gains)
    return np.where(volts < 0, thrust * reverse_ratio, thrust)
