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
- corrections finer than a minimum pulse ride on the surge's own edges: when the surge
  switches (both thrusters together, two operations it spends anyway), one thruster follows
  the other later by the time the correction needs, any length, no operation added. While
  such a correction is wanted, the surge's next edge is brought forward within its
  hysteresis (from 30% of it on; the memory still gives the mean). Without this the finest
  move is a minimum pulse, which turns AMC ROV-IV by about 13 degrees from rest: a hold either
  sat up to half of that off (a pulse would overshoot further) or bounced between two
  corrections at every gap, up to 190 operations a minute (bench/RESULTS.md, relay wear).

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
    # Share of the surge hysteresis from which a wanted fine correction brings the surge's edge
    # forward (1: never). 0.3: heading hold 1.65 deg RMS at 133 operations a minute over 10
    # seeds (0.5: 1.90 at 132, 0.2: 1.55 at 145, the worst seed at 168).
    early_edge: float = 0.3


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
        self.edge_corrections = 0  # corrections made on a surge edge (no operation of their own)
        self._lag_index = -1  # 0 port, 1 starboard: the thruster that follows the surge edge late
        self._lag_level = 0
        self._lag_end_s = -math.inf

    def _surge(self, dt: float, demand: float, early: bool = False) -> int:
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
        edge = self.params.early_edge * h if early else h
        if self.surge_level == 0 and self._surge_error_s > edge:
            return sign
        if self.surge_level != 0 and self._surge_error_s < -edge:
            return 0
        return self.surge_level

    def _still_to_turn(self, rate: float) -> float:
        """Heading the vehicle still gains from yaw rate `rate` if nothing more is done."""
        p = self.params
        return rate * p.lead_s + math.copysign(p.coast_a_rad * math.log1p(p.coast_b_s_rad * abs(rate)), rate)

    def _rate_change(self, heading_error_rad: float, yaw_rate_rad_s: float) -> float:
        """The yaw-rate change whose coast ends on the target (the wanted rate capped)."""
        p = self.params
        e = heading_error_rad - yaw_rate_rad_s * p.lead_s
        wanted = math.copysign(
            min(p.max_rate_rad_s, math.expm1(min(abs(e) / p.coast_a_rad, 20.0)) / p.coast_b_s_rad), e
        )
        return wanted - yaw_rate_rad_s

    def update(
        self, t_s: float, surge_demand: float, heading_error_rad: float, yaw_rate_rad_s: float
    ) -> tuple[float, float]:
        """(port, starboard) in {-1, 0, 1}; heading_error = target - heading (positive: turn right)."""
        p = self.params
        dt = 0.0 if self._last_t is None else min(max(t_s - self._last_t, 0.0), 0.5)
        self._last_t = t_s
        predicted = heading_error_rad - self._still_to_turn(yaw_rate_rad_s)
        change = self._rate_change(heading_error_rad, yaw_rate_rad_s)
        # A correction finer than a minimum pulse is wanted: bring the surge's edge forward.
        fine = (
            t_s >= self._pulse_end_s
            and abs(predicted) > p.band_rad
            and abs(change) / p.yaw_accel_rad_s2 < p.min_pulse_s
        )
        old_surge = self.surge_level
        self.surge_level = self._surge(dt, surge_demand, fine)
        if t_s >= self._pulse_end_s:
            self._pulse_dir = 0
            if abs(predicted) > p.band_rad and t_s - self._last_pulse_s >= p.min_gap_s:
                # The rate whose coast ends on the target (capped), and the pulse that sets it.
                pulse = change
                width = abs(pulse) / p.yaw_accel_rad_s2
                if width < p.min_pulse_s and pulse * predicted > 0:
                    # The smallest pulse gives more than is wanted: make it only when the
                    # heading it leads to is nearer the target than the one we are heading for.
                    after = yaw_rate_rad_s + math.copysign(p.yaw_accel_rad_s2 * p.min_pulse_s, pulse)
                    if abs(heading_error_rad - self._still_to_turn(after)) >= abs(predicted):
                        pulse = 0.0
                if pulse * predicted > 0:
                    width = max(p.min_pulse_s, min(p.max_pulse_s, width))
                    self._pulse_dir = 1 if pulse > 0 else -1
                    self._pulse_end_s = t_s + width
                    self._last_pulse_s = t_s
                    self.corrections += 1
        s = self.surge_level
        if s != old_surge and self._pulse_dir == 0 and abs(predicted) > p.band_rad and change * predicted > 0:
            # The surge edge carries the correction: the thruster that should push less (on
            # the way up) or more (on the way down) keeps its old level for the time the
            # rate change needs. Turning right wants port above starboard.
            right = change > 0
            self._lag_index = (1 if right else 0) if s > old_surge else (0 if right else 1)
            self._lag_level = old_surge
            self._lag_end_s = t_s + min(p.max_pulse_s, abs(change) / p.yaw_accel_rad_s2)
            self.edge_corrections += 1
        if self._pulse_dir or t_s >= self._lag_end_s:
            self._lag_index = -1
        port = stbd = float(s)
        if self._lag_index == 0:
            port = float(self._lag_level)
        elif self._lag_index == 1:
            stbd = float(self._lag_level)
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
