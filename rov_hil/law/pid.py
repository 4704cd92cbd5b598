"""A PID law shaped for relay actuation: boundary layer, clamped integral, output deadzone.

Gains are a PidGains; the state of one law is a record of PID_DTYPE (the integral and the
time of the last update, NaN before the first).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rov_hil.core.jit import jitable, kernel

PID_DTYPE = np.dtype([("integral", "f8"), ("last_t_s", "f8")])


class PidGains(NamedTuple):
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    limit: float = 1.0  # output saturation
    # Errors inside the boundary layer ask for nothing from the proportional term: a relay
    # cannot give a small push without switching, and switching wears it out.
    boundary: float = 0.0
    # Demands below this are dropped for the same reason (the relay bank would turn a
    # demand of 0.01 into a 50 ms pulse every five seconds).
    output_deadzone: float = 0.0
    integral_limit: float = 0.3  # anti-windup: the integral's share of the output


@jitable
def reset(s):
    s.integral = 0.0
    s.last_t_s = np.nan


@jitable
def update(s, g, t_s, error, error_rate):
    """Demand in [-limit, limit] for an error and its measured rate of change."""
    last = s.last_t_s
    dt = 0.0 if last != last else min(max(t_s - last, 0.0), 0.5)
    s.last_t_s = t_s
    if abs(error) <= g.boundary:
        shaped = 0.0
    else:
        shaped = error - g.boundary if error > 0 else error + g.boundary
    if g.ki > 0:
        s.integral += error * dt
        cap = g.integral_limit / g.ki
        s.integral = max(-cap, min(cap, s.integral))
    out = g.kp * shaped + g.ki * s.integral + g.kd * error_rate
    if abs(out) < g.output_deadzone:
        return 0.0
    return max(-g.limit, min(g.limit, out))


@kernel
def update_of(states, j, g, t_s, error, error_rate):
    """update() of law j of an array of PID states (the entry point Python calls)."""
    return update(states[j], g, t_s, error, error_rate)


__all__ = ["PID_DTYPE", "PidGains", "reset", "update", "update_of"]
