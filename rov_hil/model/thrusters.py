"""Thrust law of the bilge-pump thrusters (paper Section 4.3) and thrust allocation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
