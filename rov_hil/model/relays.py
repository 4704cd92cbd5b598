"""The relay bank: three switch motor controllers, each at -supply, 0 or +supply.

A pilot or controller asks for a continuous demand in [-1, 1]; relays can only switch. The
bank turns demands into relay levels in one of three ways:

- "synchronous" time-proportioning: a fixed cycle shared by every thruster, each relay on
  from the start of the cycle for |demand| x cycle (so port and starboard switch together
  and a yaw correction only moves one off-edge: it costs no operation). A pulse or a gap
  shorter than the minimum pulse is not made: the demand rounds to off or full and the
  difference is remembered and paid back in later cycles (the mean level still equals the
  demand). At most one pick-up and one drop-out per relay per cycle.
- "proportional": a first-order sigma-delta per thruster, hysteresis on its error integral.
- "threshold": on above on_threshold, off below off_threshold (hysteresis).

A switching budget (rov_hil.core.wear.RelayBudget: rated operations, target life) chooses the
cycle, and with priority "wear" the bank refuses a switch-on that the relay's budget (a
token bucket at the allowed rate) cannot pay for; switching off is always allowed. Every
level change is counted as operations of the two physical relays of its thruster (ENABLE,
REVERSE; rov_hil.core.wear). Contacts follow the commanded level after the switch delay.
Nothing here can produce a fourth level.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

from rov_hil.core.wear import RELAY_NAMES, THRUSTER_LETTERS, RelayBudget, WearReport, transition_ops

RelayMode = Literal["proportional", "threshold", "synchronous"]
RELAY_MODES = ("proportional", "threshold", "synchronous")
LEVELS = (-1, 0, 1)
# Share of each relay's allowed rate that the steady modulation of a partial demand may use;
# the rest is left for corrections, turns and mode changes.
MODULATION_SHARE = 0.6
BUCKET_S = 60.0  # the budget's token bucket holds this many seconds of the allowed rate


def to_us(t_s: float) -> int:
    """Seconds to integer microseconds (the relay and replay clocks)."""
    return int(round(t_s * 1e6))


def cycle_for_budget(budget: RelayBudget, min_dwell_s: float, mode: RelayMode = "synchronous") -> float:
    """Time-proportioning cycle that keeps a steady partial demand within the budget.

    A forward partial demand costs an ENABLE relay two operations per cycle (pick-up and
    drop-out), so the cycle is 2 / (share x allowed rate). The sigma-delta's cycle is set at
    half demand, where it switches most, and also costs two operations per cycle.
    """
    allowed_per_s = budget.enable_per_min / 60.0 * MODULATION_SHARE
    cycle = 2.0 / allowed_per_s if allowed_per_s > 0 else math.inf
    return max(cycle, 4.0 * max(min_dwell_s, 1e-3))


@dataclass
class _Channel:
    level: int = 0
    last_switch_s: float = -math.inf
    error_s: float = 0.0  # integral of (demand - level) dt
    last_update_s: float | None = None
    # (microsecond the contacts reach it, level): integer microseconds, so a change stamped t
    # acts at exactly t + switch delay, on any clock and after any number of steps.
    pending: list[tuple[int, int]] = field(default_factory=list)
    contact_level: int = 0
    switches: int = 0  # level changes
    en_ops: int = 0
    rev_ops: int = 0
    refused: int = 0  # switch-ons the budget refused
    # synchronous mode
    cycle: int | None = None
    cycle_sign: int = 0
    cycle_request_s: float = 0.0  # on-time wanted in this cycle (demand + remembered error)
    cycle_on_s: float = 0.0  # on-time delivered in this cycle
    cycle_done: bool = False  # dropped out this cycle: no second pulse
    cycle_carry_s: float = 0.0  # error integral at the cycle's start (owed on-time)
    # a channel of its own: mode and cycle (None: the bank's)
    mode: str | None = None
    cycle_s: float | None = None
    # budget token buckets (operations available), per physical relay
    en_tokens: float = 0.0
    rev_tokens: float = 0.0


class RelayBank:
    """Turns continuous demands into relay levels, with dwell time, contact delay and budget."""

    def __init__(
        self,
        n: int = 3,
        *,
        min_dwell_s: float = 0.05,
        switch_delay_s: float = 0.01,
        mode: RelayMode = "proportional",
        on_threshold: float = 0.5,
        off_threshold: float = 0.25,
        cycle_s: float | None = None,
        budget: RelayBudget | None = None,
        min_pulse_s: float | None = None,
    ) -> None:
        if mode not in RELAY_MODES:
            raise ValueError(f"relay mode must be one of {', '.join(RELAY_MODES)}, got {mode!r}")
        if not 0 <= off_threshold <= on_threshold <= 1:
            raise ValueError("relay thresholds need 0 <= off <= on <= 1")
        self.mode: RelayMode = mode
        self.min_dwell_s = min_dwell_s
        self.switch_delay_s = switch_delay_s
        self.budget = budget
        # Time-proportioning cycle at a demand of 0.5. Without a budget the shortest pulse (at
        # demands near 0 or 1) equals the minimum dwell; with one, the budget sets it.
        if cycle_s is None:
            cycle_s = (
                cycle_for_budget(budget, min_dwell_s, mode) if budget is not None else 4.0 * max(min_dwell_s, 1e-3)
            )
        self.cycle_s = cycle_s
        if not self.cycle_s > 0:
            raise ValueError("relay cycle must be positive")
        # Synchronous mode: pulses and gaps shorter than this round to off / full (remembered).
        self.min_pulse_s = min_pulse_s if min_pulse_s is not None else max(min_dwell_s, 0.15 * self.cycle_s)
        self.on_threshold = on_threshold
        self.off_threshold = off_threshold
        self._channels = [_Channel() for _ in range(n)]
        self._bucket_t_s: float | None = None
        for ch in self._channels:
            ch.en_tokens, ch.rev_tokens = self._capacity("EN"), self._capacity("REV")

    # -- what the bank has done --------------------------------------------------------------

    @property
    def levels(self) -> tuple[int, ...]:
        """Levels the firmware commands now (what SERVO_OUTPUT_RAW reports)."""
        return tuple(c.level for c in self._channels)

    @property
    def switch_count(self) -> int:
        """Thruster level changes so far (the old figure; see `operations` for relay wear)."""
        return sum(c.switches for c in self._channels)

    def channel_switches(self, index: int) -> int:
        return self._channels[index].switches

    @property
    def operations(self) -> dict[str, int]:
        """Operations of each physical relay so far (P_EN, P_REV, S_EN, ...)."""
        out = dict.fromkeys(RELAY_NAMES, 0)
        for letter, ch in zip(THRUSTER_LETTERS, self._channels):
            out[f"{letter}_EN"] = ch.en_ops
            out[f"{letter}_REV"] = ch.rev_ops
        return out

    @property
    def operation_count(self) -> int:
        return sum(c.en_ops + c.rev_ops for c in self._channels)

    @property
    def refused_count(self) -> int:
        """Switch-ons the budget refused (priority "wear")."""
        return sum(c.refused for c in self._channels)

    def wear(self, seconds: float) -> WearReport:
        """Operations so far as a WearReport over `seconds` of flight."""
        return WearReport(self.operations, seconds, self.switch_count, self.budget or RelayBudget())

    def set_channel(self, index: int, mode: RelayMode | None, cycle_s: float | None = None) -> None:
        """Give one thruster its own modulation (None: the bank's mode and cycle)."""
        if mode is not None and mode not in RELAY_MODES:
            raise ValueError(f"relay mode must be one of {', '.join(RELAY_MODES)}, got {mode!r}")
        if cycle_s is not None and not cycle_s > 0:
            raise ValueError("relay cycle must be positive")
        ch = self._channels[index]
        ch.mode, ch.cycle_s = mode, cycle_s

    # -- commanding ---------------------------------------------------------------------------

    def command(self, t_s: float, demands: Sequence[float]) -> tuple[int, ...]:
        """Update with continuous demands in [-1, 1] at time t_s; return commanded levels."""
        self._refill(t_s)
        for ch, demand in zip(self._channels, demands):
            d = 0.0 if not math.isfinite(demand) else max(-1.0, min(1.0, float(demand)))
            dt = 0.0
            if ch.last_update_s is not None:
                dt = max(t_s - ch.last_update_s, 0.0)
                ch.error_s += (d - ch.level) * dt
            ch.last_update_s = t_s
            mode = ch.mode or self.mode
            if mode == "synchronous":
                ch.cycle_on_s += abs(ch.level) * dt
                target = self._synchronous(ch, d, t_s)
            elif t_s - ch.last_switch_s + 1e-12 < self.min_dwell_s:
                continue
            elif mode == "proportional":
                target = self._proportional(ch, d)
            else:
                target = self._threshold(ch, d)
            if target != ch.level and t_s - ch.last_switch_s + 1e-12 < self.min_dwell_s:
                continue
            if target != ch.level and not self._affordable(ch, target):
                ch.refused += 1
                continue
            self._switch(ch, t_s, target)
        return self.levels

    def force(self, t_s: float, levels: Sequence[int]) -> tuple[int, ...]:
        """Set relay levels directly (replaying a log, or a board's reported relay states)."""
        self._refill(t_s)
        for ch, level in zip(self._channels, levels):
            if level not in LEVELS:
                raise ValueError(f"relay level must be -1, 0 or 1, got {level!r}")
            self._switch(ch, t_s, int(level))
            ch.last_update_s = t_s
        return self.levels

    def contacts(self, t_s: float) -> tuple[int, ...]:
        """Levels the contacts are actually at by t_s (commanded level after the delay)."""
        now = to_us(t_s)
        out = []
        for ch in self._channels:
            pending = ch.pending
            while pending and pending[0][0] <= now:
                ch.contact_level = pending.pop(0)[1]
            out.append(ch.contact_level)
        return tuple(out)

    def contact_changes(self, t0_s: float, t1_s: float) -> list[list[tuple[int, int]]]:
        """Per relay, the contact changes (microsecond, level) due in (t0_s, t1_s), not yet
        applied: what a simulator step needs to apply a change in the middle of the step."""
        a, b = to_us(t0_s), to_us(t1_s)
        return [[(t, lv) for t, lv in ch.pending if a < t < b] for ch in self._channels]

    def restore(self, contacts: Sequence[int], levels: Sequence[int], commanded_s: Sequence[float | None]) -> None:
        """Start between a command and its contacts: contacts where they were, the commanded
        levels on their way (each reaching the contacts switch_delay_s after commanded_s)."""
        for ch, c, lv, at in zip(self._channels, contacts, levels, commanded_s):
            ch.contact_level, ch.level = int(c), int(lv)
            ch.pending = [] if lv == c or at is None else [(to_us(at) + to_us(self.switch_delay_s), int(lv))]
            if at is not None:
                ch.last_switch_s = at

    def _switch(self, ch: _Channel, t_s: float, target: int) -> None:
        if target == ch.level:
            return
        en, rev = transition_ops(ch.level, target)
        ch.en_ops += en
        ch.rev_ops += rev
        ch.en_tokens -= en
        ch.rev_tokens -= rev
        ch.level = target
        ch.last_switch_s = t_s
        ch.switches += 1
        ch.pending.append((to_us(t_s) + to_us(self.switch_delay_s), target))

    # -- the budget ---------------------------------------------------------------------------

    def _capacity(self, kind: str) -> float:
        if self.budget is None:
            return math.inf
        return self.budget.allowed_per_min(f"P_{kind}") / 60.0 * BUCKET_S

    def _refill(self, t_s: float) -> None:
        if self.budget is None:
            return
        if self._bucket_t_s is not None and t_s > self._bucket_t_s:
            dt = t_s - self._bucket_t_s
            en_rate = self.budget.allowed_per_min("P_EN") / 60.0
            rev_rate = self.budget.allowed_per_min("P_REV") / 60.0
            cap_en, cap_rev = self._capacity("EN"), self._capacity("REV")
            for ch in self._channels:
                ch.en_tokens = min(cap_en, ch.en_tokens + en_rate * dt)
                ch.rev_tokens = min(cap_rev, ch.rev_tokens + rev_rate * dt)
        self._bucket_t_s = t_s if self._bucket_t_s is None else max(self._bucket_t_s, t_s)

    def _affordable(self, ch: _Channel, target: int) -> bool:
        """Priority "wear": a switch-on needs the operations it costs and the drop-out after it."""
        if self.budget is None or self.budget.priority != "wear" or target == 0:
            return True  # switching off is always allowed: off is the safe state
        en, rev = transition_ops(ch.level, target)
        back_en, back_rev = transition_ops(target, 0)
        return ch.en_tokens >= en + back_en and ch.rev_tokens >= rev + back_rev

    # -- the modulators -----------------------------------------------------------------------

    def _synchronous(self, ch: _Channel, d: float, t_s: float) -> int:
        cycle = self.cycle_s
        k = math.floor(t_s / cycle + 1e-9)
        sign = 1 if d > 0 else -1 if d < 0 else 0
        if k != ch.cycle:
            self._new_cycle(ch, k, sign)
        if sign == 0:
            return 0
        if sign != ch.cycle_sign:
            if ch.level != 0:
                return 0  # the demand changed sign: drop out first (a reversal goes through off)
            self._new_cycle(ch, k, sign)  # off already: the new sign's pulse may start now
        # This cycle's on-time: the demand's plus what earlier cycles owe (the error integral
        # at the cycle's start), rounded to none or all of the cycle when a pulse or a gap
        # would be shorter than the minimum pulse; the rounding is owed in turn.
        request = abs(d) * cycle + sign * ch.cycle_carry_s
        if request > cycle - self.min_pulse_s:
            return sign
        if ch.level == sign:
            if ch.cycle_on_s + 1e-9 >= request:
                ch.cycle_done = True
                return 0
            return sign
        if ch.cycle_done or request < self.min_pulse_s:
            return 0
        return sign if ch.cycle_on_s + 1e-9 < request else 0

    def _new_cycle(self, ch: _Channel, k: int, sign: int) -> None:
        if sign != ch.cycle_sign:
            ch.error_s = 0.0  # what a forward demand was owed means nothing in reverse
        cap = 0.5 * self.cycle_s
        ch.error_s = max(-cap, min(cap, ch.error_s))
        ch.cycle, ch.cycle_sign, ch.cycle_carry_s = k, sign, ch.error_s
        ch.cycle_on_s, ch.cycle_done = 0.0, False

    def _proportional(self, ch: _Channel, d: float) -> int:
        lo, hi = math.floor(d), math.ceil(d)
        if lo == hi:
            ch.error_s = 0.0
            return int(lo)
        # First-order sigma-delta with hysteresis h on the error integral: the relay sits at
        # hi until it has delivered h seconds too much, then at lo until h too little, so the
        # mean level is the demand and a demand of 0.5 makes one cycle of cycle_s.
        h = (ch.cycle_s or self.cycle_s) / 8.0
        ch.error_s = max(-2.0 * h, min(2.0 * h, ch.error_s))
        if ch.level not in (lo, hi):
            # Demand moved past this level (e.g. changed sign): go to the nearer candidate.
            return int(lo if abs(d - lo) <= abs(d - hi) else hi)
        if ch.level == hi and ch.error_s < -h:
            return int(lo)
        if ch.level == lo and ch.error_s > h:
            return int(hi)
        return ch.level

    def _threshold(self, ch: _Channel, d: float) -> int:
        mag = abs(d)
        if ch.level != 0 and (mag < self.off_threshold or math.copysign(1, d) != ch.level):
            return 1 if d >= self.on_threshold else -1 if d <= -self.on_threshold else 0
        if ch.level == 0 and mag >= self.on_threshold:
            return 1 if d > 0 else -1
        return ch.level
