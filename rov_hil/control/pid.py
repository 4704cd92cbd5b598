"""A PID law shaped for relay actuation, for one loop: rov_hil.law.pid behind a small class."""

from __future__ import annotations

import numpy as np

from rov_hil.law import pid as law
from rov_hil.law.pid import PidGains

__all__ = ["Pid", "PidGains"]


class Pid:
    """PID on (error, error rate) with a clamped integral, a boundary layer and a deadzone."""

    def __init__(self, gains: PidGains) -> None:
        self.gains = gains
        self._state = np.zeros(1, law.PID_DTYPE)
        self.reset()

    @property
    def integral(self) -> float:
        return float(self._state["integral"][0])

    def reset(self) -> None:
        self._state["integral"] = 0.0
        self._state["last_t_s"] = np.nan

    def update(self, t_s: float, error: float, error_rate: float) -> float:
        """Demand in [-limit, limit] for an error and its measured rate of change."""
        gains = PidGains(*(float(v) for v in self.gains))
        return float(law.update_of(self._state, 0, gains, float(t_s), float(error), float(error_rate)))
