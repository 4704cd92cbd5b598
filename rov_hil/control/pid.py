"""A PID law shaped for relay actuation."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PidGains:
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


class Pid:
    """PID on (error, error rate) with a clamped integral, a boundary layer and a deadzone."""

    def __init__(self, gains: PidGains) -> None:
        self.gains = gains
        self.integral = 0.0
        self._last_t: float | None = None

    def reset(self) -> None:
        self.integral = 0.0
        self._last_t = None

    def update(self, t_s: float, error: float, error_rate: float) -> float:
        """Demand in [-limit, limit] for an error and its measured rate of change."""
        g = self.gains
        dt = 0.0 if self._last_t is None else min(max(t_s - self._last_t, 0.0), 0.5)
        self._last_t = t_s
        if abs(error) <= g.boundary:
            shaped = 0.0
        else:
            shaped = error - g.boundary if error > 0 else error + g.boundary
        if g.ki > 0:
            self.integral += error * dt
            cap = g.integral_limit / g.ki
            self.integral = max(-cap, min(cap, self.integral))
        out = g.kp * shaped + g.ki * self.integral + g.kd * error_rate
        if abs(out) < g.output_deadzone:
            return 0.0
        return max(-g.limit, min(g.limit, out))
