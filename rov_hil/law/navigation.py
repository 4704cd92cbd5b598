"""The board's navigation estimate from its sensor messages: what the autopilot sees.

Attitude (heading and yaw rate), the pressure depth and its rate (a filtered difference:
there is no velocity sensor), and the external position with its ground velocity when a
positioning source reports one. One vehicle's estimate is a record of NAV_DTYPE (NaN: not
heard yet); Nav is what the mode laws read.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rov_hil.core.jit import jitable, kernel

DEPTH_RATE_TAU_S = 0.3

NAV_DTYPE = np.dtype([
    ("depth_m", "f8"), ("depth_t_s", "f8"), ("depth_rate_m_s", "f8"),
    ("yaw_rad", "f8"), ("yaw_rate_rad_s", "f8"),
    ("north_m", "f8"), ("east_m", "f8"), ("vn_m_s", "f8"), ("ve_m_s", "f8"),
    ("depth_rate_tau_s", "f8"),
])


class Nav(NamedTuple):
    """The navigation state at one control tick; NaN where a source has not been heard."""

    t_s: float
    depth_m: float
    depth_rate_m_s: float
    yaw_rad: float
    yaw_rate_rad_s: float
    north_m: float
    east_m: float
    vn_m_s: float  # velocity over ground, from the positioning source
    ve_m_s: float


def new_navs(vehicles: int, depth_rate_tau_s: float = DEPTH_RATE_TAU_S) -> np.ndarray:
    s = np.zeros(vehicles, NAV_DTYPE)
    for name in ("depth_m", "depth_t_s", "north_m", "east_m", "vn_m_s", "ve_m_s"):
        s[name] = np.nan
    s["depth_rate_tau_s"] = depth_rate_tau_s
    return s


@jitable
def attitude(s, yaw_rad, yaw_rate_rad_s):
    s.yaw_rad = yaw_rad
    s.yaw_rate_rad_s = yaw_rate_rad_s


@jitable
def depth(s, t_s, depth_m):
    """A pressure-sensor depth; its rate is a filtered difference (no velocity sensor)."""
    last, last_t = s.depth_m, s.depth_t_s
    if last == last and last_t == last_t and t_s > last_t:
        raw = (depth_m - last) / (t_s - last_t)
        a = min(1.0, (t_s - last_t) / s.depth_rate_tau_s)
        s.depth_rate_m_s += a * (raw - s.depth_rate_m_s)
    s.depth_m = depth_m
    s.depth_t_s = t_s


@jitable
def position(s, north_m, east_m, vn_m_s, ve_m_s):
    s.north_m = north_m
    s.east_m = east_m
    s.vn_m_s = vn_m_s
    s.ve_m_s = ve_m_s


@jitable
def state(s, t_s):
    """The estimate at t_s (depth 0 before the first pressure sample)."""
    d = s.depth_m
    return Nav(t_s, d if d == d else 0.0, s.depth_rate_m_s, s.yaw_rad, s.yaw_rate_rad_s, s.north_m, s.east_m,
               s.vn_m_s, s.ve_m_s)


# -- the entry points Python calls (one vehicle j of an array of estimates) -------------------


@kernel
def attitude_of(states, j, yaw_rad, yaw_rate_rad_s):
    attitude(states[j], yaw_rad, yaw_rate_rad_s)


@kernel
def depth_of(states, j, t_s, depth_m):
    depth(states[j], t_s, depth_m)


@kernel
def position_of(states, j, north_m, east_m, vn_m_s, ve_m_s):
    position(states[j], north_m, east_m, vn_m_s, ve_m_s)


__all__ = ["DEPTH_RATE_TAU_S", "NAV_DTYPE", "Nav", "attitude", "attitude_of", "depth", "depth_of", "new_navs",
           "position", "position_of", "state"]
