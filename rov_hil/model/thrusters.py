"""Thrust law of the bilge-pump thrusters (paper Section 4.3) and thrust allocation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rov_hil.core.jit import jitable
from rov_hil.core.thrust import thrust_N, thrust_N_array
from rov_hil.model.vehicle import Vehicle


@dataclass(frozen=True)
class ThrustLaw:
    """T = gain * k * sign(V) * max(|V| - V0, 0), scaled by the reverse ratio when V < 0."""

    k_N_per_V: float
    deadband_V: float
    reverse_ratio: float
    gains: tuple[float, ...]

    def thrust_N(self, voltages_V) -> list[float]:
        """Thrust of each thruster [N] for its terminal voltage [V] (Python floats)."""
        return [thrust_N(volts, self.k_N_per_V, self.deadband_V, self.reverse_ratio, gain)
                for volts, gain in zip(voltages_V, self.gains)]

    def thrust_N_array(self, voltages_V: np.ndarray) -> np.ndarray:
        """Vectorised thrust for voltages of shape (..., n_thrusters)."""
        return thrust_N_array(voltages_V, self.k_N_per_V, self.deadband_V, self.reverse_ratio, self.gains)


def thrust_law(vehicle: Vehicle) -> ThrustLaw:
    """The vehicle's thrust law, with the thruster_gain and reverse_thrust_ratio effects."""
    fx = vehicle.effects
    gains = tuple(
        fx.get("thruster_gain", t.name) if t.name in ("port", "starboard", "vertical") else 1.0
        for t in vehicle.thrusters
    )
    ratio = vehicle.reverse_ratio
    if "reverse_thrust_ratio" in fx.values:
        ratio = fx.get("reverse_thrust_ratio", "ratio")
    return ThrustLaw(vehicle.k_N_per_V, vehicle.deadband_V, ratio, gains)


@jitable
def lag_factors(dt_s, time_constant_s):
    """(decay, mean gain) of the first-order thrust lag over a step (both 0 without a lag)."""
    if time_constant_s <= 0.0:
        return 0.0, 0.0
    decay = math.exp(-dt_s / time_constant_s)
    return decay, time_constant_s / dt_s * (1.0 - decay)


@jitable
def lagged(thrust_N, target_N, decay, mean_gain):
    """A step with the target held: the lag's exact mean thrust over the step (the end-of-step
    value would lead the true lag by half a step) and its thrust at the end."""
    return target_N + (thrust_N - target_N) * mean_gain, target_N + (thrust_N - target_N) * decay


@jitable
def lag_piece(thrust_N, target_N, h_s, time_constant_s):
    """A piece of h_s of a step with the target held: the lag's integral over it [N s] and its
    thrust at the end (a contact that changes inside a step cuts the step into pieces)."""
    decay = math.exp(-h_s / time_constant_s)
    return (target_N * h_s + (thrust_N - target_N) * time_constant_s * (1.0 - decay),
            target_N + (thrust_N - target_N) * decay)


def allocation_matrix(vehicle: Vehicle) -> np.ndarray:
    """B (6 x n): tau = B @ T, columns [d_i ; r_i x d_i] per thruster."""
    cols = []
    for t in vehicle.thrusters:
        d = np.array(t.direction, dtype=float)
        r = np.array(t.position_m, dtype=float)
        cols.append(np.concatenate([d, np.cross(r, d)]))
    return np.array(cols).T


def allocate(matrix_rows: tuple[tuple[float, ...], ...], thrust_N) -> list[float]:
    """tau = B T on Python floats (B given as a tuple of its 6 rows)."""
    return [sum(b * t for b, t in zip(row, thrust_N)) for row in matrix_rows]
