"""The relay bank: three switch motor controllers, each at -supply, 0 or +supply.

A pilot or controller asks for a continuous demand in [-1, 1]; relays can only switch. The
bank turns demands into relay levels either by time-proportioning (a first-order
sigma-delta modulator that never switches faster than the minimum dwell time, so the mean
level over a window equals the demand) or by a plain threshold with hysteresis. Contacts
follow the commanded level after the switch delay. Nothing here can produce a fourth level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence

RelayMode = Literal["proportional", "threshold"]
LEVELS = (-1, 0, 1)


@dataclass
class _Channel:
    level: int = 0
    last_switch_s: float = -math.inf
    error_s: float = 0.0  # integral of (demand - level) dt
    last_update_s: float | None = None
    pending: list[tuple[float, int]] | None = None  # (time contacts reach it, level)
    contact_level: int = 0
    switches: int = 0


class RelayBank:
    """Turns continuous demands into relay levels, with dwell time and contact delay."""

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
    ) -> None:
        if mode not in ("proportional", "threshold"):
            raise ValueError(f"relay mode must be 'proportional' or 'threshold', got {mode!r}")
        if not 0 <= off_threshold <= on_threshold <= 1:
            raise ValueError("relay thresholds need 0 <= off <= on <= 1")
        self.mode: RelayMode = mode
        self.min_dwell_s = min_dwell_s
        self.switch_delay_s = switch_delay_s
        # Time-proportioning cycle at a demand of 0.5. The default makes the shortest pulse
        # (at demands near 0 or 1) equal to the minimum dwell; a longer cycle switches less.
        self.cycle_s = cycle_s if cycle_s is not None else 4.0 * max(min_dwell_s, 1e-3)
        if self.cycle_s <= 0:
            raise ValueError("relay cycle must be positive")
        self.on_threshold = on_threshold
        self.off_threshold = off_threshold
        self._channels = [_Channel(pending=[]) for _ in range(n)]

    @property
    def levels(self) -> tuple[int, ...]:
        """Levels the firmware commands now (what SERVO_OUTPUT_RAW reports)."""
        return tuple(c.level for c in self._channels)

    @property
    def switch_count(self) -> int:
        """Total relay transitions so far (relays wear out; chattering costs energy)."""
        return sum(c.switches for c in self._channels)

    def command(self, t_s: float, demands: Sequence[float]) -> tuple[int, ...]:
        """Update with continuous demands in [-1, 1] at time t_s; return commanded levels."""
        for ch, demand in zip(self._channels, demands):
            d = 0.0 if not math.isfinite(demand) else max(-1.0, min(1.0, float(demand)))
            if ch.last_update_s is not None:
                ch.error_s += (d - ch.level) * max(t_s - ch.last_update_s, 0.0)
            ch.last_update_s = t_s
            if t_s - ch.last_switch_s + 1e-12 < self.min_dwell_s:
                continue
            target = self._proportional(ch, d) if self.mode == "proportional" else self._threshold(ch, d)
            self._switch(ch, t_s, target)
        return self.levels

    def force(self, t_s: float, levels: Sequence[int]) -> tuple[int, ...]:
        """Set relay levels directly (replaying a log, or a board's reported relay states)."""
        for ch, level in zip(self._channels, levels):
            if level not in LEVELS:
                raise ValueError(f"relay level must be -1, 0 or 1, got {level!r}")
            self._switch(ch, t_s, int(level))
            ch.last_update_s = t_s
        return self.levels

    def contacts(self, t_s: float) -> tuple[int, ...]:
        """Levels the contacts are actually at by t_s (commanded level after the delay)."""
        out = []
        for ch in self._channels:
            pending = ch.pending
            while pending and pending[0][0] <= t_s + 1e-12:
                ch.contact_level = pending.pop(0)[1]
            out.append(ch.contact_level)
        return tuple(out)

    def _switch(self, ch: _Channel, t_s: float, target: int) -> None:
        if target == ch.level:
            return
        ch.level = target
        ch.last_switch_s = t_s
        ch.switches += 1
        ch.pending.append((t_s + self.switch_delay_s, target))

    def _proportional(self, ch: _Channel, d: float) -> int:
        lo, hi = math.floor(d), math.ceil(d)
        if lo == hi:
            ch.error_s = 0.0
            return int(lo)
        # First-order sigma-delta with hysteresis h on the error integral: the relay sits at
        # hi until it has delivered h seconds too much, then at lo until h too little, so the
        # mean level is the demand and a demand of 0.5 makes one cycle of cycle_s.
        h = self.cycle_s / 8.0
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
