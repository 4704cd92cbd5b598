"""The board's navigation estimate from its sensor messages (what the autopilot sees)."""

from __future__ import annotations

from rov_hil.control.autopilot import NavState
from rov_hil.telemetry import Attitude, LocalPositionNed, ScaledPressure2


class Navigator:
    """Builds NavState from attitude, pressure and (optional) external position samples."""

    def __init__(self, depth_rate_tau_s: float = 0.3) -> None:
        self._tau = depth_rate_tau_s
        self._depth: float | None = None
        self._depth_t: float | None = None
        self.depth_rate_m_s = 0.0
        self.yaw_rad = 0.0
        self.yaw_rate_rad_s = 0.0
        self.north_m: float | None = None
        self.east_m: float | None = None
        self.vn_m_s: float | None = None
        self.ve_m_s: float | None = None

    def attitude(self, yaw_rad: float, yaw_rate_rad_s: float) -> None:
        self.yaw_rad, self.yaw_rate_rad_s = yaw_rad, yaw_rate_rad_s

    def depth(self, t_s: float, depth_m: float) -> None:
        """A pressure-sensor depth; its rate is a filtered difference (no velocity sensor)."""
        if self._depth is not None and self._depth_t is not None and t_s > self._depth_t:
            raw = (depth_m - self._depth) / (t_s - self._depth_t)
            a = min(1.0, (t_s - self._depth_t) / self._tau)
            self.depth_rate_m_s += a * (raw - self.depth_rate_m_s)
        self._depth, self._depth_t = depth_m, t_s

    def position(self, north_m: float, east_m: float, vn_m_s: float | None = None, ve_m_s: float | None = None) -> None:
        self.north_m, self.east_m = north_m, east_m
        self.vn_m_s, self.ve_m_s = vn_m_s, ve_m_s

    def observe(self, records, t_s: float) -> None:
        """Take the navigation inputs out of a batch of the vehicle's own messages."""
        for rec in records:
            if isinstance(rec, Attitude):
                self.attitude(rec.yaw_rad, rec.yawspeed_rad_s)
            elif isinstance(rec, ScaledPressure2):
                self.depth(t_s, rec.depth_m)
            elif isinstance(rec, LocalPositionNed):
                self.position(rec.x_m, rec.y_m, rec.vx_m_s, rec.vy_m_s)

    def state(self, t_s: float) -> NavState:
        return NavState(t_s, self._depth if self._depth is not None else 0.0, self.depth_rate_m_s,
                        self.yaw_rad, self.yaw_rate_rad_s, self.north_m, self.east_m, self.vn_m_s, self.ve_m_s)
