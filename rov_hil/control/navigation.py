"""The board's navigation estimate from its sensor messages (what the autopilot sees), for one
vehicle: rov_hil.law.navigation fed from the vehicle's own records."""

from __future__ import annotations

import math

from rov_hil.control.autopilot import NavState
from rov_hil.law import navigation as law
from rov_hil.telemetry import Attitude, LocalPositionNed, ScaledPressure2


def _known(v: float) -> float | None:
    return None if math.isnan(v) else v


def _nan(v: float | None) -> float:
    return math.nan if v is None else float(v)


class Navigator:
    """Builds NavState from attitude, pressure and (optional) external position samples."""

    def __init__(self, depth_rate_tau_s: float = law.DEPTH_RATE_TAU_S) -> None:
        self._state = law.new_navs(1, depth_rate_tau_s)
        self._v = self._state[0]

    def _get(name: str):
        return property(lambda self: _known(float(self._v[name])))

    north_m = _get("north_m")
    east_m = _get("east_m")
    vn_m_s = _get("vn_m_s")
    ve_m_s = _get("ve_m_s")
    del _get

    @property
    def depth_rate_m_s(self) -> float:
        return float(self._v["depth_rate_m_s"])

    @property
    def yaw_rad(self) -> float:
        return float(self._v["yaw_rad"])

    @property
    def yaw_rate_rad_s(self) -> float:
        return float(self._v["yaw_rate_rad_s"])

    def attitude(self, yaw_rad: float, yaw_rate_rad_s: float) -> None:
        law.attitude_of(self._state, 0, float(yaw_rad), float(yaw_rate_rad_s))

    def depth(self, t_s: float, depth_m: float) -> None:
        """A pressure-sensor depth; its rate is a filtered difference (no velocity sensor)."""
        law.depth_of(self._state, 0, float(t_s), float(depth_m))

    def position(self, north_m: float, east_m: float, vn_m_s: float | None = None, ve_m_s: float | None = None) -> None:
        law.position_of(self._state, 0, float(north_m), float(east_m), _nan(vn_m_s), _nan(ve_m_s))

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
        v = self._v
        depth = float(v["depth_m"])
        return NavState(t_s, 0.0 if math.isnan(depth) else depth, float(v["depth_rate_m_s"]), float(v["yaw_rad"]),
                        float(v["yaw_rate_rad_s"]), self.north_m, self.east_m, self.vn_m_s, self.ve_m_s)
