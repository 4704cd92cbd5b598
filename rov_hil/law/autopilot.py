"""The onboard autopilot's mode laws: ArduSub's modes on a vehicle whose thrusters are relays.

Inputs are what the board measures (navigation.Nav) and what the pilot asks (Pilot); the
output is three continuous demands (port, starboard, vertical) in [-1, 1] for the relay
bank. Positive vertical demand pushes the vehicle down (ROV-LINK.md sign convention).

- MANUAL: the sticks, mixed.
- STABILIZE: the main pair holds the heading at the pilot's surge (timed steering, or PD
  through the relay bank's time-proportioning); the pilot's vertical stick.
- ALT_HOLD: STABILIZE with the depth held by the depth PID.
- POSHOLD, GUIDED: drive to a position target, then hold it and its heading.
- AUTO: a mission's legs by line-of-sight guidance on the course over ground; the crab angle
  a cross current needs is measured from the ground velocity (or learnt by integral LOS
  without one); the last waypoint is held once the mission is done.
- SURFACE: full up until shallower than the surface depth.

One vehicle's autopilot is a record of AP_DTYPE (its targets, guidance, filters, and the
records of its depth and heading PIDs and its steering); its gains a record whose fields
are rov_hil.control.autopilot.AutopilotParams'. A mission is an array of waypoints, one row
(north, east, depth, speed, acceptance radius) each; no rows: no mission.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rov_hil.core.floats import hypot, wrap
from rov_hil.core.jit import jitable, kernel
from rov_hil.law import pid, steering
from rov_hil.law.pid import PID_DTYPE, PidGains
from rov_hil.law.steering import STEER_DTYPE, SteeringParams

MAX_SURGE_M_S = 0.78  # steady speed at full relay thrust (MODEL.md)
MANUAL, STABILIZE, ALT_HOLD, POSHOLD, GUIDED, AUTO, SURFACE, NO_LAW = range(8)
MODE_IDS = {"MANUAL": MANUAL, "STABILIZE": STABILIZE, "ALT_HOLD": ALT_HOLD, "POSHOLD": POSHOLD,
            "GUIDED": GUIDED, "AUTO": AUTO, "SURFACE": SURFACE}
NORTH, EAST, DEPTH, SPEED, ACCEPT = range(5)  # a waypoint row
_STEER_CUTOFF_RAD = math.radians(60)  # PD steering drives only within this of the course
_DRIFT_MIN_SPEED_M_S = 0.3  # the crab angle is measured only while making way
_NOMINAL_SPEED_M_S = 0.45  # the survey speed at which the ILOS integral is a lateral current

AP_DTYPE = np.dtype([
    ("depth_pid", PID_DTYPE), ("heading_pid", PID_DTYPE), ("steer", STEER_DTYPE),
    # NaN: none set
    ("heading_target_rad", "f8"), ("depth_target_m", "f8"), ("target_north_m", "f8"), ("target_east_m", "f8"),
    ("guided_yaw_rad", "f8"),
    # the mission's guidance: the active waypoint (-1: no mission yet), cross- and along-track
    ("active_waypoint", "i8"), ("cross_track_m", "f8"), ("along_track_m", "f8"), ("finished", "b1"),
    ("los_integral", "f8"), ("drift_rad", "f8"),
    ("last_mode", "i8"),  # -1: none (a mode is entered on the next update)
])


class Pilot(NamedTuple):
    """Stick demands in [-1, 1]: forward, yaw (positive turns to starboard), vertical (positive up)."""

    forward: float = 0.0
    yaw: float = 0.0
    vertical: float = 0.0


def new_autopilots(vehicles: int) -> np.ndarray:
    """Autopilots at power-on (reset)."""
    s = np.zeros(vehicles, AP_DTYPE)
    for name in ("heading_target_rad", "depth_target_m", "target_north_m", "target_east_m", "guided_yaw_rad"):
        s[name] = np.nan
    for law in ("depth_pid", "heading_pid", "steer"):
        s[law]["last_t_s"] = np.nan
    s["steer"]["pulse_end_s"] = s["steer"]["last_pulse_s"] = s["steer"]["lag_end_s"] = -np.inf
    s["steer"]["lag_index"] = -1
    s["active_waypoint"] = s["last_mode"] = -1
    return s


@jitable
def reset(s):
    """Power-on: no targets, no mission guidance, no mode, no trim learnt."""
    pid.reset(s.depth_pid)
    pid.reset(s.heading_pid)
    steering.reset(s.steer)
    steering.forget_trim(s.steer)
    s.heading_target_rad = np.nan
    s.depth_target_m = np.nan
    s.target_north_m = np.nan
    s.target_east_m = np.nan
    s.guided_yaw_rad = np.nan
    s.active_waypoint = -1
    s.cross_track_m = 0.0
    s.along_track_m = 0.0
    s.finished = False
    s.los_integral = 0.0
    s.drift_rad = 0.0
    s.last_mode = -1


@jitable
def set_mission(s):
    """A new mission: guidance from its first waypoint."""
    s.active_waypoint = 0
    s.cross_track_m = 0.0
    s.along_track_m = 0.0
    s.finished = False
    s.los_integral = 0.0


@jitable
def manual_demands(x, r, z):
    """The board's MANUAL: ArduSub's MANUAL for a differential relay vehicle, from
    MANUAL_CONTROL's x and r (per 1000) and z (0 .. 1000, 500 neutral), each clamped to its
    range first: port = x + r, starboard = x - r, vertical = -(z - 500) / 500 (z above 500
    asks for up; positive vertical thrust pushes down), each clamped to [-1, 1]. Unlike
    mix(), the sum saturates (the C++ port's manual_demands does the same)."""
    x = (-1000 if x < -1000 else (1000 if x > 1000 else x)) / 1000.0
    r = (-1000 if r < -1000 else (1000 if r > 1000 else r)) / 1000.0
    z = 0 if z < 0 else (1000 if z > 1000 else z)
    port, stbd, vertical = x + r, x - r, -(z - 500) / 500.0
    return (-1.0 if port < -1.0 else (1.0 if port > 1.0 else port),
            -1.0 if stbd < -1.0 else (1.0 if stbd > 1.0 else stbd),
            -1.0 if vertical < -1.0 else (1.0 if vertical > 1.0 else vertical))


@jitable
def mix(surge, yaw):
    """Differential mixing; yaw keeps its authority when the sum would saturate."""
    surge = max(-1.0, min(1.0, surge))
    yaw = max(-1.0, min(1.0, yaw))
    room = 1.0 - abs(yaw)
    surge = max(-room, min(room, surge))
    return surge + yaw, surge - yaw


@jitable
def steering_params(P):
    """The timed steering's parameters: the autopilot's band, lead, gap and surge cycle."""
    d = steering.DEFAULTS
    return SteeringParams(P.steer_band_rad, P.steer_lead_s, d.coast_a_rad, d.coast_b_s_rad, d.max_rate_rad_s,
                          d.yaw_accel_rad_s2, d.min_pulse_s, d.max_pulse_s, P.steer_gap_s, P.steer_surge_cycle_s,
                          d.early_edge, P.steer_trim, P.steer_trim_ki, P.steer_trim_kp)


@jitable
def _depth_gains(P):
    return PidGains(P.depth_kp, P.depth_ki, P.depth_kd, 1.0, P.depth_boundary_m, P.depth_deadzone, 0.3)


@jitable
def _heading_gains(P):
    return PidGains(P.heading_kp, P.heading_ki, P.heading_kd, 1.0, P.heading_boundary_rad, P.heading_deadzone, 0.3)


@jitable
def _heading_demand(s, P, nav, pilot_yaw):
    if abs(pilot_yaw) > 0.05:
        # The pilot is turning: follow the stick, and hold wherever they stop.
        s.heading_target_rad = nav.yaw_rad
        pid.reset(s.heading_pid)
        return pilot_yaw
    if s.heading_target_rad != s.heading_target_rad:
        s.heading_target_rad = nav.yaw_rad
    error = wrap(s.heading_target_rad - nav.yaw_rad)
    return pid.update(s.heading_pid, _heading_gains(P), nav.t_s, error, -nav.yaw_rate_rad_s)


@jitable
def _depth_demand(s, P, nav, pilot_vertical):
    if abs(pilot_vertical) > 0.05:
        s.depth_target_m = nav.depth_m
        pid.reset(s.depth_pid)
        return -pilot_vertical
    if s.depth_target_m != s.depth_target_m:
        s.depth_target_m = nav.depth_m
    error = s.depth_target_m - nav.depth_m
    return pid.update(s.depth_pid, _depth_gains(P), nav.t_s, error, -nav.depth_rate_m_s)


@jitable
def _main_pair(s, P, nav, surge, pilot_yaw, timed):
    """Port and starboard demands that hold the heading target at a surge demand."""
    if not timed or abs(pilot_yaw) > 0.05:
        if abs(pilot_yaw) > 0.05:
            steering.reset(s.steer)
        elif P.pivot_turn_rad > 0 and s.heading_target_rad == s.heading_target_rad:
            error = wrap(s.heading_target_rad - nav.yaw_rad)
            if abs(error) > P.pivot_turn_rad:
                # Far off: pivot on one thruster at full (no reversing relay moves), the law
                # takes over again within the angle.
                pid.reset(s.heading_pid)
                return (1.0, 0.0) if error > 0 else (0.0, 1.0)
        return mix(surge, _heading_demand(s, P, nav, pilot_yaw))
    if s.heading_target_rad != s.heading_target_rad:
        s.heading_target_rad = nav.yaw_rad
    error = wrap(s.heading_target_rad - nav.yaw_rad)
    if abs(error) > P.steer_turn_rad:
        # Far off (a lane end): spin on the spot at full, both thrusters opposed; the timed
        # corrections stop the spin on the new heading.
        steering.reset(s.steer)
        return (1.0, -1.0) if error > 0 else (-1.0, 1.0)
    return steering.update(s.steer, steering_params(P), nav.t_s, surge, error, nav.yaw_rate_rad_s)


@jitable
def _drive_to_heading(s, P, nav, heading_rad, speed_demand, timed):
    s.heading_target_rad = heading_rad
    err = wrap(heading_rad - nav.yaw_rad)
    # Turn on the spot when far off course; drive only when roughly pointed.
    if timed:
        # Full ahead or nothing: a part surge would be rounded to off and on again.
        surge = speed_demand if abs(err) < P.steer_turn_rad else 0.0
    else:
        surge = speed_demand * max(0.0, math.cos(err)) ** 4.0 if abs(err) < _STEER_CUTOFF_RAD else 0.0
    return _main_pair(s, P, nav, surge, 0.0, timed)


@jitable
def _drift_angle(s, P, nav):
    """Low-passed angle between course over ground and heading (NaN without velocity)."""
    if nav.vn_m_s != nav.vn_m_s or nav.ve_m_s != nav.ve_m_s:
        return np.nan
    # Only while making way: slow or stopped, the ground velocity is mostly the current's
    # and its angle to the heading says nothing about the crab needed at speed.
    if hypot(nav.vn_m_s, nav.ve_m_s) > _DRIFT_MIN_SPEED_M_S:
        raw = max(-0.6, min(0.6, wrap(math.atan2(nav.ve_m_s, nav.vn_m_s) - nav.yaw_rad)))
        a = 0.02 / P.drift_filter_s
        s.drift_rad = s.drift_rad + a * wrap(raw - s.drift_rad)
    return s.drift_rad


@jitable
def _crab_speed(s, P):
    """Lateral current [m/s] the ILOS integral has learnt, at the nominal survey speed."""
    beta = math.atan(P.los_integral_gain * s.los_integral / P.los_lookahead_m)
    return _NOMINAL_SPEED_M_S * math.sin(beta)


@jitable
def _carry_crab(s, P, old_alpha, a_north, a_east, b_north, b_east):
    # The integral is a lateral current in the old leg's frame; express it in the new leg's
    # frame so a reversed lane starts with the right crab angle, not from zero.
    cn, ce = -math.sin(old_alpha) * _crab_speed(s, P), math.cos(old_alpha) * _crab_speed(s, P)
    alpha = math.atan2(b_east - a_east, b_north - a_north)
    lateral = -cn * math.sin(alpha) + ce * math.cos(alpha)
    ratio = max(-0.9, min(0.9, lateral / _NOMINAL_SPEED_M_S))
    if P.los_integral_gain <= 0:
        s.los_integral = 0.0
        return
    s.los_integral = math.tan(math.asin(ratio)) * P.los_lookahead_m / P.los_integral_gain


@jitable
def _goto(s, P, nav, pilot):
    vertical = _depth_demand(s, P, nav, 0.0)
    if s.target_north_m != s.target_north_m or nav.north_m != nav.north_m:
        port, stbd = mix(pilot.forward, _heading_demand(s, P, nav, pilot.yaw))
        return port, stbd, vertical
    dn, de = s.target_north_m - nav.north_m, s.target_east_m - nav.east_m
    dist = hypot(dn, de)
    if dist > 0.3:
        speed = min(1.0, P.pos_kp * dist)
        port, stbd = _drive_to_heading(s, P, nav, math.atan2(de, dn), speed, P.steer_timed >= 0.5)
        return port, stbd, vertical
    if s.guided_yaw_rad == s.guided_yaw_rad:
        s.heading_target_rad = s.guided_yaw_rad
    port, stbd = _main_pair(s, P, nav, 0.0, 0.0, P.steer_timed >= 0.5)
    return port, stbd, vertical


@jitable
def _auto(s, P, nav, wps):
    n = wps.shape[0]
    if n == 0 or nav.north_m != nav.north_m:
        return 0.0, 0.0, _depth_demand(s, P, nav, 0.0)
    while True:
        if s.finished:
            # Mission complete: hold station on the last waypoint rather than drift away.
            s.target_north_m, s.target_east_m = wps[n - 1, NORTH], wps[n - 1, EAST]
            s.guided_yaw_rad = np.nan
            return _goto(s, P, nav, Pilot(0.0, 0.0, 0.0))
        k = s.active_waypoint if s.active_waypoint > 0 else 0
        if k == 0:
            # Reach the first waypoint directly, then follow the legs.
            s.depth_target_m = wps[0, DEPTH]
            dn, de = wps[0, NORTH] - nav.north_m, wps[0, EAST] - nav.east_m
            if hypot(dn, de) < wps[0, ACCEPT]:
                s.active_waypoint = 1
                s.los_integral = 0.0
                continue
            s.cross_track_m = 0.0
            speed = min(min(1.0, wps[0, SPEED] / MAX_SURGE_M_S), P.pos_kp * hypot(dn, de))
            port, stbd = _drive_to_heading(s, P, nav, math.atan2(de, dn), speed, P.steer_timed >= 0.5)
            return port, stbd, _depth_demand(s, P, nav, 0.0)
        s.depth_target_m = wps[k, DEPTH]
        alpha = math.atan2(wps[k, EAST] - wps[k - 1, EAST], wps[k, NORTH] - wps[k - 1, NORTH])
        length = hypot(wps[k, EAST] - wps[k - 1, EAST], wps[k, NORTH] - wps[k - 1, NORTH])
        rn, re = nav.north_m - wps[k - 1, NORTH], nav.east_m - wps[k - 1, EAST]
        along = rn * math.cos(alpha) + re * math.sin(alpha)
        cross = -rn * math.sin(alpha) + re * math.cos(alpha)
        s.cross_track_m, s.along_track_m = cross, along
        if along >= length - wps[k, ACCEPT] * 0.5:
            if k + 1 >= n:
                s.finished = True
                continue
            s.active_waypoint = k + 1
            _carry_crab(s, P, alpha, wps[k, NORTH], wps[k, EAST], wps[k + 1, NORTH], wps[k + 1, EAST])
            continue
        break
    # Line-of-sight guidance on the course over ground. A vehicle with no sway thruster can
    # only meet a cross current by crabbing; the crab (drift) angle is measured from the
    # positioning source's ground velocity, filtered, and subtracted from the course the LOS
    # law asks for. With no ground velocity, integral LOS learns it instead.
    delta = P.los_lookahead_m
    course = alpha - math.atan(cross / delta)
    drift = _drift_angle(s, P, nav)
    if drift != drift:
        sigma = P.los_integral_gain
        e = cross + sigma * s.los_integral
        s.los_integral += 0.02 * delta * cross / (delta * delta + e * e)
        heading = alpha - math.atan((cross + sigma * s.los_integral) / delta)
    else:
        heading = course - drift
    remaining = length - along
    speed = min(1.0, wps[k, SPEED] / MAX_SURGE_M_S)
    timed = P.auto_steer_timed >= 0.5
    if timed or P.auto_full_thrust >= 0.5:
        # Timed steering flies the legs at full thrust: a relay cannot hold part speed
        # without switching, and coasting in a cross current costs cross-track.
        speed = 1.0
    elif remaining < P.auto_slow_m:
        # Slowing into the lane's end: a vehicle that turns late overshoots the next lane.
        speed *= max(0.4, remaining / P.auto_slow_m)
    port, stbd = _drive_to_heading(s, P, nav, heading, speed, timed)
    return port, stbd, _depth_demand(s, P, nav, 0.0)


@jitable
def _enter(s, mode, nav, wps):
    pid.reset(s.depth_pid)
    pid.reset(s.heading_pid)
    steering.reset(s.steer)
    s.heading_target_rad = nav.yaw_rad
    if mode != GUIDED or s.depth_target_m != s.depth_target_m:
        s.depth_target_m = nav.depth_m
    if mode == POSHOLD or (mode == GUIDED and s.target_north_m != s.target_north_m):
        if nav.north_m == nav.north_m:
            s.target_north_m, s.target_east_m = nav.north_m, nav.east_m
            s.guided_yaw_rad = nav.yaw_rad
    if mode == AUTO and wps.shape[0] > 0:
        s.active_waypoint = s.active_waypoint if s.active_waypoint > 0 else 0
        s.cross_track_m = 0.0
        s.along_track_m = 0.0
        s.finished = False
        s.los_integral = 0.0


@jitable
def update(s, P, mode, nav, pilot, wps):
    """Demands (port, starboard, vertical) of the mode's law; run at the control rate."""
    if mode != s.last_mode:
        _enter(s, mode, nav, wps)
    s.last_mode = mode
    if mode == MANUAL:
        port, stbd = mix(pilot.forward, pilot.yaw)
        return port, stbd, -pilot.vertical
    if mode == SURFACE:
        return 0.0, 0.0, -1.0 if nav.depth_m > P.surface_depth_m else 0.0
    if mode == STABILIZE:
        port, stbd = _main_pair(s, P, nav, pilot.forward, pilot.yaw, P.steer_timed >= 0.5)
        return port, stbd, -pilot.vertical
    if mode == ALT_HOLD:
        port, stbd = _main_pair(s, P, nav, pilot.forward, pilot.yaw, P.steer_timed >= 0.5)
        return port, stbd, _depth_demand(s, P, nav, pilot.vertical)
    if mode in (POSHOLD, GUIDED):
        return _goto(s, P, nav, pilot)
    if mode == AUTO:
        return _auto(s, P, nav, wps)
    return 0.0, 0.0, 0.0


# -- the entry points Python calls (one vehicle j of an array of autopilots) -----------------


@kernel
def update_of(states, j, params, mode, nav, pilot, wps):
    return update(states[j], params[j], mode, nav, pilot, wps)


@kernel
def reset_of(states, j):
    reset(states[j])


@kernel
def set_mission_of(states, j):
    set_mission(states[j])


__all__ = [
    "ALT_HOLD",
    "AP_DTYPE",
    "AUTO",
    "GUIDED",
    "MANUAL",
    "MAX_SURGE_M_S",
    "MODE_IDS",
    "NO_LAW",
    "POSHOLD",
    "STABILIZE",
    "SURFACE",
    "Pilot",
    "manual_demands",
    "mix",
    "new_autopilots",
    "reset",
    "reset_of",
    "set_mission",
    "set_mission_of",
    "steering_params",
    "update",
    "update_of",
]
