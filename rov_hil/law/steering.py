"""Steering a differential relay vehicle within a switching budget: timed pulses, not PWM.

A relay-switched pair of main thrusters cannot give a small yaw torque: the smallest thing it
can do is one thruster on (or off) for one minimum dwell, which at rest turns AMC ROV-IV by
about 13 degrees. Time-proportioning a yaw demand therefore switches several times a
second. The timed steering spends operations only where they buy heading:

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

Pure logic on measurements; outputs are port and starboard demands in {-1, 0, 1}. The state
of one vehicle's steering is a record of STEER_DTYPE; its parameters a SteeringParams.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rov_hil.core.jit import jitable, kernel


class SteeringParams(NamedTuple):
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
    # A steady yaw torque while surging (a weak or fouled thruster: `hil diagnose`'s
    # thruster_gain): the share of the surge's on-time the stronger thruster is held off,
    # so the pair's mean yaw torque is nil and the corrections only mend the ripple.
    # Positive: starboard held off (the port thruster is the weak one); 0: none. Without it
    # a port thruster at 0.70 of nominal held heading 13.6 deg RMS at best within 180
    # operations a minute (hil tune); with it 2.45 deg at 176 (bench/RESULTS.md, hil tune).
    trim: float = 0.0
    trim_ki: float = 0.0  # the trim learnt: per rad of heading error per second while surging (0: fixed)
    # The trim's proportional part: per rad of heading error after the lead, while surging.
    # The relay cycling that balances the pair then steers it finely too, and fewer
    # corrections are wanted: on the port-at-0.70 vehicle at hil tune's timing (8 s surge
    # cycle), over ten seeds, 2.18 -> 1.87 deg RMS and 183 -> 148 operations a minute with 2/rad
    # (tests/test_control_trim.py).
    trim_kp: float = 0.0


DEFAULTS = SteeringParams()

STEER_DTYPE = np.dtype([
    ("surge_level", "i8"), ("surge_error_s", "f8"),
    ("last_t_s", "f8"),  # NaN: not updated since the reset
    ("pulse_end_s", "f8"), ("pulse_dir", "i8"), ("last_pulse_s", "f8"),
    ("corrections", "i8"),
    ("edge_corrections", "i8"),  # corrections made on a surge edge (no operation of their own)
    ("lag_index", "i8"),  # 0 port, 1 starboard: the thruster that follows the surge edge late (-1: none)
    ("lag_level", "i8"), ("lag_end_s", "f8"),
    # the trim's sigma-delta (the stronger thruster held off, its memory) and the trim learnt
    ("trim_off", "b1"), ("trim_error_s", "f8"), ("trim_learned", "f8"),
])


@jitable
def reset(s):
    s.surge_level = 0
    s.surge_error_s = 0.0
    s.last_t_s = np.nan
    s.pulse_end_s = -np.inf
    s.pulse_dir = 0
    s.last_pulse_s = -np.inf
    s.corrections = 0
    s.edge_corrections = 0
    s.lag_index = -1
    s.lag_level = 0
    s.lag_end_s = -np.inf
    s.trim_off = False
    s.trim_error_s = 0.0
    # The trim learnt is kept: it is the vehicle's (a weak thruster), not the manoeuvre's,
    # and a spin, a pilot's turn or a mode change resets the steering. forget_trim clears it
    # (power-on).


@jitable
def forget_trim(s):
    s.trim_learned = 0.0


@jitable
def _sigma_delta(error_s, on, duty, dt, edge, h):
    """One step of a two-state sigma-delta at `duty` (0..1): the integral of what was asked
    less what was given, clamped to +-2h, turns the state on above +edge and off below -edge.
    (error_s, on) after the step."""
    error_s = max(-2 * h, min(2 * h, error_s + (duty - (1.0 if on else 0.0)) * dt))
    if not on and error_s > edge:
        return error_s, True
    if on and error_s < -edge:
        return error_s, False
    return error_s, on


@jitable
def _trim(s, p, dt, level, error_rad, lead_error_rad):
    """Which main thruster is held off this tick while surging (0 port, 1 starboard, -1
    none): the stronger one, by a sigma-delta at duty 1 - |trim|, so the pair's mean yaw
    torque is nil. The trim is the parameter's, plus what the integral of the heading error
    while surging has learnt, plus trim_kp times the error the lead predicts (positive:
    starboard held off): the relay cycling that balances the pair steers it finely too. The
    hysteresis is a quarter of the gap between corrections: at duty one half a trim cycle is
    two gaps."""
    trim = 0.0
    if level != 0:
        # Ahead, holding starboard off turns right (a positive error asks for more trim); astern
        # it turns left: the same thruster is the stronger, the learning's sign follows the surge.
        s.trim_learned = max(-0.6, min(0.6, s.trim_learned + p.trim_ki * error_rad * level * dt))
        trim = max(-0.9, min(0.9, p.trim + s.trim_learned + p.trim_kp * lead_error_rad * level))
    if trim == 0.0:  # not surging, or nothing to trim
        s.trim_off = False
        s.trim_error_s = 0.0
        return -1
    h = max(p.min_gap_s, p.min_pulse_s) / 4.0
    s.trim_error_s, on = _sigma_delta(s.trim_error_s, not s.trim_off, 1.0 - abs(trim), dt, h, h)
    s.trim_off = not on
    if on:
        return -1
    return 1 if trim > 0 else 0


@jitable
def _surge(s, p, dt, demand, early):
    d = max(-1.0, min(1.0, demand))
    if abs(d) >= 0.97:
        s.surge_error_s = 0.0
        return 1 if d > 0 else -1
    if abs(d) <= 0.03:
        s.surge_error_s = 0.0
        return 0
    sign = 1 if d > 0 else -1
    if s.surge_level != 0 and s.surge_level != sign:
        s.surge_level = 0
        s.surge_error_s = 0.0
    h = p.surge_cycle_s / 8.0  # sigma-delta hysteresis: one cycle at d = 0.5 is 8 h
    edge = p.early_edge * h if early else h  # a fine correction waiting brings the edge forward
    s.surge_error_s, on = _sigma_delta(s.surge_error_s, s.surge_level != 0, abs(d), dt, edge, h)
    return sign if on else 0


@jitable
def still_to_turn(p, rate):
    """Heading the vehicle still gains from yaw rate `rate` if nothing more is done."""
    return rate * p.lead_s + math.copysign(p.coast_a_rad * math.log1p(p.coast_b_s_rad * abs(rate)), rate)


@jitable
def _rate_change(p, heading_error_rad, yaw_rate_rad_s):
    """The yaw-rate change whose coast ends on the target (the wanted rate capped)."""
    e = heading_error_rad - yaw_rate_rad_s * p.lead_s
    wanted = math.copysign(
        min(p.max_rate_rad_s, math.expm1(min(abs(e) / p.coast_a_rad, 20.0)) / p.coast_b_s_rad), e)
    return wanted - yaw_rate_rad_s


@jitable
def update(s, p, t_s, surge_demand, heading_error_rad, yaw_rate_rad_s):
    """(port, starboard) in {-1, 0, 1}; heading_error = target - heading (positive: turn right)."""
    last = s.last_t_s
    dt = 0.0 if last != last else min(max(t_s - last, 0.0), 0.5)
    s.last_t_s = t_s
    lead_error = heading_error_rad - yaw_rate_rad_s * p.lead_s
    if s.surge_level != 0 and (p.trim != 0.0 or p.trim_ki > 0.0 or p.trim_kp > 0.0):
        # Trimmed surging: the trim's own ripple turns the vehicle back within its cycle; a
        # coast to rest is not what follows, so the corrections see the lead alone.
        predicted = lead_error
    else:
        predicted = heading_error_rad - still_to_turn(p, yaw_rate_rad_s)
    change = _rate_change(p, heading_error_rad, yaw_rate_rad_s)
    # A correction finer than a minimum pulse is wanted: bring the surge's edge forward.
    fine = t_s >= s.pulse_end_s and abs(predicted) > p.band_rad and abs(change) / p.yaw_accel_rad_s2 < p.min_pulse_s
    old_surge = s.surge_level
    s.surge_level = _surge(s, p, dt, surge_demand, fine)
    if t_s >= s.pulse_end_s:
        s.pulse_dir = 0
        if abs(predicted) > p.band_rad and t_s - s.last_pulse_s >= p.min_gap_s:
            # The rate whose coast ends on the target (capped), and the pulse that sets it.
            pulse = change
            width = abs(pulse) / p.yaw_accel_rad_s2
            if width < p.min_pulse_s and pulse * predicted > 0:
                # The smallest pulse gives more than is wanted: make it only when the
                # heading it leads to is nearer the target than the one we are heading for.
                after = yaw_rate_rad_s + math.copysign(p.yaw_accel_rad_s2 * p.min_pulse_s, pulse)
                if abs(heading_error_rad - still_to_turn(p, after)) >= abs(predicted):
                    pulse = 0.0
            if pulse * predicted > 0:
                width = max(p.min_pulse_s, min(p.max_pulse_s, width))
                s.pulse_dir = 1 if pulse > 0 else -1
                s.pulse_end_s = t_s + width
                s.last_pulse_s = t_s
                s.corrections += 1
    level = s.surge_level
    if level != old_surge and s.pulse_dir == 0 and abs(predicted) > p.band_rad and change * predicted > 0:
        # The surge edge carries the correction: the thruster that should push less (on the
        # way up) or more (on the way down) keeps its old level for the time the rate change
        # needs. Turning right wants port above starboard.
        right = change > 0
        if level > old_surge:
            s.lag_index = 1 if right else 0
        else:
            s.lag_index = 0 if right else 1
        s.lag_level = old_surge
        s.lag_end_s = t_s + min(p.max_pulse_s, abs(change) / p.yaw_accel_rad_s2)
        s.edge_corrections += 1
    if s.pulse_dir != 0 or t_s >= s.lag_end_s:
        s.lag_index = -1
    port = stbd = float(level)
    off = _trim(s, p, dt, level, heading_error_rad, lead_error)
    if off >= 0 and s.lag_index < 0 and s.pulse_dir == 0:
        if off == 1:
            stbd = 0.0
        else:
            port = 0.0
    if s.lag_index == 0:
        port = float(s.lag_level)
    elif s.lag_index == 1:
        stbd = float(s.lag_level)
    if s.pulse_dir != 0:
        # Turning right (positive yaw) wants port > starboard: drop starboard when surging
        # ahead, run port when coasting (and mirror for reverse surge).
        right = s.pulse_dir > 0
        if level > 0:
            if right:
                stbd = 0.0
            else:
                port = 0.0
        elif level < 0:
            if right:
                port = 0.0
            else:
                stbd = 0.0
        else:
            port, stbd = (1.0, 0.0) if right else (0.0, 1.0)
    return port, stbd


@kernel
def update_of(states, j, p, t_s, surge_demand, heading_error_rad, yaw_rate_rad_s):
    """update() of steering j of an array of steering states (the entry point Python calls)."""
    return update(states[j], p, t_s, surge_demand, heading_error_rad, yaw_rate_rad_s)


@kernel
def reset_of(states, j):
    reset(states[j])


__all__ = ["DEFAULTS", "STEER_DTYPE", "SteeringParams", "forget_trim", "reset", "reset_of", "still_to_turn", "update",
           "update_of"]
