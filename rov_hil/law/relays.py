"""The relay bank's law: continuous demands in [-1, 1] to relay levels -1, 0, +1, per vehicle.

Three switch motor controllers per vehicle (any number of channels), in one of three modes:

- SYNCHRONOUS time-proportioning: a cycle shared by every thruster, each relay on from the
  start of the cycle for |demand| x cycle (so port and starboard switch together and a yaw
  correction only moves one off-edge: it costs no operation). A pulse or a gap shorter than
  the minimum pulse is not made: the demand rounds to off or full and the difference is
  remembered and paid back in later cycles (the mean level still equals the demand). At
  most one pick-up and one drop-out per relay per cycle.
- PROPORTIONAL: a first-order sigma-delta per thruster, hysteresis on its error integral.
- THRESHOLD: on above on_threshold, off below off_threshold (hysteresis).

A channel may have a mode and cycle of its own (ch_mode >= 0, ch_cycle_s > 0). No relay
switches again within the minimum dwell. With a switching budget the bank keeps a token
bucket per physical relay (ENABLE, REVERSE) at the budget's allowed rate, holding BUCKET_S
of it; with priority "wear" it refuses a switch-on the bucket cannot pay for together with
its drop-out (switching off is always allowed: off is the safe state). Every level change is
counted as operations of the two physical relays of its thruster (rov_hil.core.wear).

Contacts follow the commanded level after the switch delay, on the integer-microsecond
clock (a change stamped t acts at exactly t + delay, on any clock and after any number of
steps): each channel queues its changes in flight, oldest first.

The state of one vehicle's bank is one record of BANK_DTYPE, room for MAX_CHANNELS channels
of which the first `channels` are used; the functions here take that record (`b`). Every
bank has the one record type, whatever its size: numba names a compiled helper by its
argument types without a record's layout, so helpers compiled for two layouts would share a
name, and a process that loads both from the cache runs one layout's code on the other's
records (wrong levels, or a crash). The C++ port (firmware/src/relays.cpp) is held to this law tick by
tick (tests/test_firmware_board_host.py).
"""

from __future__ import annotations

import math

import numpy as np

from rov_hil.core.jit import jitable, kernel
from rov_hil.core.wear import transition_ops

PROPORTIONAL, THRESHOLD, SYNCHRONOUS = 0, 1, 2  # the firmware's RELAY_MODE numbering
MODE_NAMES = ("proportional", "threshold", "synchronous")
BANK_MODE = -1  # a channel following the bank's mode
# Share of each relay's allowed rate that the steady modulation of a partial demand may use;
# the rest is left for corrections, turns and mode changes.
MODULATION_SHARE = 0.6
BUCKET_S = 60.0  # the budget's token bucket holds this many seconds of the allowed rate
MIN_PULSE_OF_CYCLE = 0.15  # synchronous pulses and gaps shorter than this share of the cycle round off
IN_FLIGHT = 8  # contact changes a channel can have on their way at once (a dwell allows one)


MAX_CHANNELS = 4  # relay channels a bank has room for (the vehicles have three thrusters)


def _bank_dtype(n: int) -> np.dtype:
    return np.dtype([
        ("channels", "i8"),  # how many of the n channels the bank uses
        ("mode", "i8"), ("min_dwell_s", "f8"), ("switch_delay_s", "f8"), ("on_threshold", "f8"),
        ("off_threshold", "f8"), ("cycle_s", "f8"),
        ("min_pulse_s", "f8"),  # NaN: max(dwell, MIN_PULSE_OF_CYCLE x cycle), as the firmware derives it
        ("has_budget", "b1"), ("wear_priority", "b1"), ("en_rate_per_s", "f8"), ("rev_rate_per_s", "f8"),
        ("en_capacity", "f8"), ("rev_capacity", "f8"),
        ("bucket_t_s", "f8"),  # NaN: never refilled
        ("ch_mode", "i8", n), ("ch_cycle_s", "f8", n),  # BANK_MODE / NaN: the bank's
        ("level", "i8", n), ("last_switch_s", "f8", n), ("error_s", "f8", n),  # error: integral of demand - level
        ("last_update_s", "f8", n),  # NaN: never commanded
        ("contact", "i8", n), ("pending_us", "i8", (n, IN_FLIGHT)), ("pending_level", "i8", (n, IN_FLIGHT)),
        ("pending", "i8", n),
        ("switches", "i8", n), ("en_ops", "i8", n), ("rev_ops", "i8", n), ("refused", "i8", n),
        # synchronous mode: this cycle's number, sign, on-time delivered, whether it dropped out
        # (no second pulse) and the error integral at its start (owed on-time)
        ("cycle_valid", "u1", n), ("cycle_k", "i8", n), ("cycle_sign", "i8", n), ("cycle_on_s", "f8", n),
        ("cycle_done", "u1", n), ("cycle_carry_s", "f8", n),
        ("en_tokens", "f8", n), ("rev_tokens", "f8", n),  # the budget's buckets (operations available)
    ])


BANK_DTYPE = _bank_dtype(MAX_CHANNELS)  # the record of one vehicle's bank: its configuration, then its channels'


def cycle_for_budget(enable_per_min: float, min_dwell_s: float) -> float:
    """Time-proportioning cycle that keeps a steady partial demand within the budget.

    A forward partial demand costs an ENABLE relay two operations per cycle (pick-up and
    drop-out), so the cycle is 2 / (share x allowed rate). The sigma-delta's cycle is set at
    half demand, where it switches most, and also costs two operations per cycle.
    """
    allowed_per_s = enable_per_min / 60.0 * MODULATION_SHARE
    cycle = 2.0 / allowed_per_s if allowed_per_s > 0 else math.inf
    return max(cycle, 4.0 * max(min_dwell_s, 1e-3))


def new_banks(vehicles: int, channels: int) -> np.ndarray:
    """Banks at rest, to be configured (rov_hil.model.relays.configure): levels 0, never switched."""
    if not 1 <= channels <= MAX_CHANNELS:
        raise ValueError(f"a relay bank has 1 to {MAX_CHANNELS} channels, not {channels}")
    b = np.zeros(vehicles, BANK_DTYPE)
    b["channels"] = channels
    b["min_pulse_s"] = np.nan
    b["bucket_t_s"] = np.nan
    b["ch_mode"] = BANK_MODE
    b["ch_cycle_s"] = np.nan
    b["last_switch_s"] = -np.inf
    b["last_update_s"] = np.nan
    return b


@jitable
def to_us(t_s):
    """Seconds to integer microseconds (the relay and replay clocks)."""
    return int(round(t_s * 1e6))


@jitable
def min_pulse(b):
    """Synchronous mode: pulses and gaps shorter than this round to off / full (remembered)."""
    if b.min_pulse_s == b.min_pulse_s:
        return b.min_pulse_s
    return max(b.min_dwell_s, MIN_PULSE_OF_CYCLE * b.cycle_s)


@jitable
def _refill(b, t_s):
    if not b.has_budget:
        return
    last = b.bucket_t_s
    if last == last and t_s > last:
        dt = t_s - last
        for c in range(b.channels):
            b.en_tokens[c] = min(b.en_capacity, b.en_tokens[c] + b.en_rate_per_s * dt)
            b.rev_tokens[c] = min(b.rev_capacity, b.rev_tokens[c] + b.rev_rate_per_s * dt)
    if last != last or t_s > last:
        b.bucket_t_s = t_s


@jitable
def _affordable(b, c, target):
    """Priority "wear": a switch-on needs the operations it costs and the drop-out after it."""
    if not b.has_budget or not b.wear_priority or target == 0:
        return True  # switching off is always allowed: off is the safe state
    en, rev = transition_ops(b.level[c], target)
    back_en, back_rev = transition_ops(target, 0)
    return b.en_tokens[c] >= en + back_en and b.rev_tokens[c] >= rev + back_rev


@jitable
def _queue(b, c, at_us, level):
    k = b.pending[c]
    if k == IN_FLIGHT:
        # More changes in flight than a relay can make within its delay: the oldest has
        # reached the contacts.
        b.contact[c] = b.pending_level[c, 0]
        for i in range(1, IN_FLIGHT):
            b.pending_us[c, i - 1] = b.pending_us[c, i]
            b.pending_level[c, i - 1] = b.pending_level[c, i]
        k -= 1
    b.pending_us[c, k] = at_us
    b.pending_level[c, k] = level
    b.pending[c] = k + 1


@jitable
def _switch(b, c, t_s, target):
    if target == b.level[c]:
        return
    en, rev = transition_ops(b.level[c], target)
    b.en_ops[c] += en
    b.rev_ops[c] += rev
    b.en_tokens[c] -= en
    b.rev_tokens[c] -= rev
    b.level[c] = target
    b.last_switch_s[c] = t_s
    b.switches[c] += 1
    _queue(b, c, to_us(t_s) + to_us(b.switch_delay_s), target)


@jitable
def _new_cycle(b, c, k, sign):
    if sign != b.cycle_sign[c]:
        b.error_s[c] = 0.0  # what a forward demand was owed means nothing in reverse
    cap = 0.5 * b.cycle_s
    b.error_s[c] = max(-cap, min(cap, b.error_s[c]))
    b.cycle_valid[c] = True
    b.cycle_k[c] = k
    b.cycle_sign[c] = sign
    b.cycle_carry_s[c] = b.error_s[c]
    b.cycle_on_s[c] = 0.0
    b.cycle_done[c] = False


@jitable
def _synchronous(b, c, d, t_s):
    cycle = b.cycle_s
    k = math.floor(t_s / cycle + 1e-9)
    sign = 1 if d > 0 else (-1 if d < 0 else 0)
    if not b.cycle_valid[c] or k != b.cycle_k[c]:
        _new_cycle(b, c, k, sign)
    if sign == 0:
        return 0
    if sign != b.cycle_sign[c]:
        if b.level[c] != 0:
            return 0  # the demand changed sign: drop out first (a reversal goes through off)
        _new_cycle(b, c, k, sign)  # off already: the new sign's pulse may start now
    # This cycle's on-time: the demand's plus what earlier cycles owe (the error integral at
    # the cycle's start), rounded to none or all of the cycle when a pulse or a gap would be
    # shorter than the minimum pulse; the rounding is owed in turn.
    shortest = min_pulse(b)
    request = abs(d) * cycle + sign * b.cycle_carry_s[c]
    if request > cycle - shortest:
        return sign
    if b.level[c] == sign:
        if b.cycle_on_s[c] + 1e-9 >= request:
            b.cycle_done[c] = True
            return 0
        return sign
    if b.cycle_done[c] or request < shortest:
        return 0
    return sign if b.cycle_on_s[c] + 1e-9 < request else 0


@jitable
def _proportional(b, c, d):
    lo, hi = math.floor(d), math.ceil(d)
    if lo == hi:
        b.error_s[c] = 0.0
        return lo
    # First-order sigma-delta with hysteresis h on the error integral: the relay sits at hi
    # until it has delivered h seconds too much, then at lo until h too little, so the mean
    # level is the demand and a demand of 0.5 makes one cycle of the channel's cycle.
    own = b.ch_cycle_s[c]
    h = (own if own > 0 else b.cycle_s) / 8.0
    e = max(-2.0 * h, min(2.0 * h, b.error_s[c]))
    b.error_s[c] = e
    level = b.level[c]
    if level != lo and level != hi:
        # Demand moved past this level (e.g. changed sign): go to the nearer candidate.
        return lo if abs(d - lo) <= abs(d - hi) else hi
    if level == hi and e < -h:
        return lo
    if level == lo and e > h:
        return hi
    return level


@jitable
def _threshold(b, c, d):
    mag = abs(d)
    level = b.level[c]
    if level != 0 and (mag < b.off_threshold or math.copysign(1.0, d) != level):
        return 1 if d >= b.on_threshold else (-1 if d <= -b.on_threshold else 0)
    if level == 0 and mag >= b.on_threshold:
        return 1 if d > 0 else -1
    return level


@jitable
def command(b, t_s, demands, row):
    """Update with continuous demands (demands[row], one per channel, in [-1, 1]) at time t_s."""
    _refill(b, t_s)
    for c in range(min(b.channels, demands.shape[1])):
        x = demands[row, c]
        d = 0.0 if not math.isfinite(x) else max(-1.0, min(1.0, x))
        dt = 0.0
        last = b.last_update_s[c]
        if last == last:
            dt = max(t_s - last, 0.0)
            b.error_s[c] += (d - b.level[c]) * dt
        b.last_update_s[c] = t_s
        mode = b.ch_mode[c] if b.ch_mode[c] != BANK_MODE else b.mode
        dwelling = t_s - b.last_switch_s[c] + 1e-12 < b.min_dwell_s
        if mode == SYNCHRONOUS:
            b.cycle_on_s[c] += abs(b.level[c]) * dt
            target = _synchronous(b, c, d, t_s)
        elif dwelling:
            continue
        elif mode == PROPORTIONAL:
            target = _proportional(b, c, d)
        else:
            target = _threshold(b, c, d)
        if target != b.level[c]:
            if dwelling:
                continue
            if not _affordable(b, c, target):
                b.refused[c] += 1
                continue
            _switch(b, c, t_s, target)


@jitable
def force(b, t_s, levels, row):
    """Set levels directly (levels[row]: a replayed log, a board's reported relays, a disarm)."""
    _refill(b, t_s)
    for c in range(min(b.channels, levels.shape[1])):
        _switch(b, c, t_s, levels[row, c])
        b.last_update_s[c] = t_s


@jitable
def contacts_at(b, now_us):
    """Bring each channel's contacts to the changes due by now_us."""
    for c in range(b.channels):
        k = b.pending[c]
        done = 0
        while done < k and b.pending_us[c, done] <= now_us:
            b.contact[c] = b.pending_level[c, done]
            done += 1
        if done:
            for i in range(done, k):
                b.pending_us[c, i - done] = b.pending_us[c, i]
                b.pending_level[c, i - done] = b.pending_level[c, i]
            b.pending[c] = k - done


# -- the entry points Python calls (one vehicle j of an array of banks) ------------------------


@kernel
def command_bank(banks, j, t_s, demands):
    """command() of bank j, demands[0] its demands."""
    command(banks[j], t_s, demands, 0)


@kernel
def force_bank(banks, j, t_s, levels):
    """force() of bank j, levels[0] its levels."""
    force(banks[j], t_s, levels, 0)


@kernel
def contacts_bank(banks, j, t_s):
    contacts_at(banks[j], to_us(t_s))


@kernel
def min_pulse_of(banks, j):
    return min_pulse(banks[j])


__all__ = [
    "BANK_DTYPE", "BANK_MODE", "BUCKET_S", "MAX_CHANNELS", "MIN_PULSE_OF_CYCLE", "MODE_NAMES", "MODULATION_SHARE",
    "PROPORTIONAL", "SYNCHRONOUS", "THRESHOLD", "command", "command_bank", "contacts_at", "contacts_bank",
    "cycle_for_budget", "force", "force_bank", "min_pulse", "min_pulse_of", "new_banks", "to_us",
]
