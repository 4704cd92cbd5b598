"""Timed steering of the main pair, for one vehicle: rov_hil.law.steering behind a small class
(the law, and why it steers so, is documented there)."""

from __future__ import annotations

import numpy as np

from rov_hil.law import steering as law
from rov_hil.law.steering import SteeringParams

__all__ = ["SteeringParams", "TimedSteering"]


class TimedSteering:
    """Common-mode surge rounded with memory, yaw by timed single-thruster corrections."""

    def __init__(self, params: SteeringParams | None = None) -> None:
        self.params = params or SteeringParams()
        self._state = np.zeros(1, law.STEER_DTYPE)
        self.reset()

    def reset(self) -> None:
        law.reset_of(self._state, 0)

    @property
    def surge_level(self) -> int:
        return int(self._state["surge_level"][0])

    @property
    def corrections(self) -> int:
        return int(self._state["corrections"][0])

    @property
    def edge_corrections(self) -> int:
        """Corrections made on a surge edge (no operation of their own)."""
        return int(self._state["edge_corrections"][0])

    def update(self, t_s: float, surge_demand: float, heading_error_rad: float,
               yaw_rate_rad_s: float) -> tuple[float, float]:
        """(port, starboard) in {-1, 0, 1}; heading_error = target - heading (positive: turn right)."""
        p = SteeringParams(*(float(v) for v in self.params))
        port, stbd = law.update_of(self._state, 0, p, float(t_s), float(surge_demand), float(heading_error_rad),
                                   float(yaw_rate_rad_s))
        return float(port), float(stbd)
