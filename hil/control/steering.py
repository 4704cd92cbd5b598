"""Steering a differential relay vehicle within a switching budget: timed pulses, not PWM.

A relay-switched pair of main thrusters cannot give a small yaw torque: the smallest thing it
can do is one thruster on (or off) for one minimum dwell, which at rest turns AMC ROV-IV by
about 13 degrees. Time-proportioning a yaw demand therefore switches several times a
second. `TimedSteering` spends operations only where they buy heading:

- the surge demand is rounded to off or full with memory (a sigma-delta on the common mode
  with a hysteresis set by the budget): both main thrusters switch together, so surging
  costs no yaw, and the mean thrust still equals the demand;
- heading is held by single, timed corrections: each control tick predicts where the
  heading would settle (error - rate x lead time); when that leaves the band and the last
  correction is far enough back, one thruster is switched (off when surging, on when
  coasting) for the time that changes the yaw rate to the rate that brings the heading back
  (width = rate change / yaw acceleration of one thruster). Each correction costs two
  ENABLE operations; the band and the shortest gap between corrections come from the budget.

Pure logic on measurements; outputs are port and starboard demands in {-1, 0, 1}.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class SteeringParams:
    band_rad: float = 0.02  # predicted settle error that earns a correction
    lead_s: float = 0.2  # control and contact delay: the rate runs on this long before a pulse acts
    # Coasting yaw: I r' = -(Nr r + Nrr r|r|), so the heading still gained from a rate r is
    # A ln(1 + B |r|) with A = I / Nrr, B = Nrr / Nr (AMC ROV-IV: 0.0754 / 0.2, 0.2 / 0.05).
    coast_a_rad: float = 0.377
    coast_b_s_rad: float = 4.0
    max_rate_rad_s: float = 0.8  # a correction never asks for more yaw rate than this
    yaw_accel_rad_s2: float = 4.4  # one main thruster's yaw acceleration (AMC ROV-IV: 0.34 N m / 0.075 kg m^2)
    min_pulse_s: float = 0.05  # the relays' minimum dwell
    max_pulse_s: float = 0.4
    min_gap_s: float = 0.5  # shortest time between two corrections (from the budget)
    surge_cycle_s: float = 6.0  # common-mode rounding cycle at half demand (from the budget)


class TimedSteering:
    """Common-mode surge rounded with memory, yaw by timed single-thruster corrections."""

    def __init__(self, params: SteeringParams | None = None) -> None:
        self.params = params or SteeringParams()
        self.reset()

    def reset(self) -> None:
        self.surge_level = 0
        self._surge_error_s = 0.0
        self._last_t: float | None = None
        self._pulse_end_s = -math.inf
        self._pulse_dir = 0
        self._last_pulse_s = -math.inf
        self.corrections = 0

    def _surge(self, dt: float, demand: float) -> int:
        d = max(-1.0, min(1.0, demand))
        if abs(d) >= 0.97:
            self._surge_error_s = 0.0
            return 1 if d > 0 else -1
        if abs(d) <= 0.03:
            self._surge_error_s = 0.0
            return 0
        sign = 1 if d > 0 else -1
        if self.surge_level not in (0, sign):
            self.surge_level, self._surge_error_s = 0, 0.0
        h = self.params.surge_cycle_s / 8.0  # sigma-delta hysteresis: one cycle at d = 0.5 is 8 h
        self._surge_error_s += (abs(d) - abs(self.surge_level)) * dt
        self._surge_error_s = max(-2 * h, min(2 * h, self._surge_error_s))
        if self.surge_level == 0 and self._surge_error_s > h:
            return sign
        if self.surge_level != 0 and self._surge_error_s < -h:
            return 0
        return self.surge_level

    def _still_to_turn(self, rate: float) -> float:
        """Heading the vehicle still gains from yaw rate `rate` if nothing more is done."""
        p = self.params
        return rate * p.lead_s + math.copysign(p.coast_a_rad * math.log1p(p.coast_b_s_rad * abs(rate)), rate)

    def update(self, t_s: float, surge_demand: float, heading_error_rad: float,
               yaw_rate_rad_s: float) -> tuple[float, float]:
        """(port, starboard) in {-1, 0, 1}; heading_error = target - heading (positive: turn right)."""
        p = self.params
        dt = 0.0 if self._last_t is None else min(max(t_s - self._last_t, 0.0), 0.5)
        self._last_t = t_s
        self.surge_level = self._surge(dt, surge_demand)
        if t_s >= self._pulse_end_s:
            self._pulse_dir = 0
            predicted = heading_error_rad - self._still_to_turn(yaw_rate_rad_s)
            if abs(predicted) > p.band_rad and t_s - self._last_pulse_s >= p.min_gap_s:
                # The rate whose coast ends on the target (capped), and the pulse that sets it.
                e = heading_error_rad - yaw_rate_rad_s * p.lead_s
                wanted = math.copysign(min(p.max_rate_rad_s, math.expm1(min(abs(e) / p.coast_a_rad, 20.0))
                                           / p.coast_b_s_rad), e)
                change = wanted - yaw_rate_rad_s
                width = abs(change) / p.yaw_accel_rad_s2
                if width < p.min_pulse_s and change * predicted > 0:
                    # The smallest pulse gives more than is wanted: make it only when the
                    # heading it leads to is nearer the target than the one we are heading for.
                    after = yaw_rate_rad_s + math.copysign(p.yaw_accel_rad_s2 * p.min_pulse_s, change)
                    if abs(heading_error_rad - self._still_to_turn(after)) >= abs(predicted):
                        change = 0.0
                if change * predicted > 0:
                    width = max(p.min_pulse_s, min(p.max_pulse_s, width))
                    self._pulse_dir = 1 if change > 0 else -1
                    self._pulse_end_s = t_s + width
                    self._last_pulse_s = t_s
                    self.corrections += 1
        s = self.surge_level
        port = stbd = float(s)
        if self._pulse_dir:
            # Turning right (positive yaw) wants port > starboard: drop starboard when surging
            # ahead, run port when coasting (and mirror for reverse surge).
            right = self._pulse_dir > 0
            if s > 0:
                stbd, port = (0.0, port) if right else (stbd, 0.0)
            elif s < 0:
                port, stbd = (0.0, stbd) if right else (port, 0.0)
            else:
                port, stbd = (1.0, 0.0) if right else (0.0, 1.0)
        return port, stbd
