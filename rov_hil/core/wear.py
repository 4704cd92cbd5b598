"""Relay wear: what a thruster's level change costs its physical relays, and how long they last.

Each thruster is switched by two relays (the reference board's wiring):

    ENABLE  (EN)  switches the motor current;     off     = EN low,  REV low
    REVERSE (REV) swaps the polarity (DPDT);      forward = EN high, REV low
                                                  reverse = EN high, REV high

REV never changes while EN is high: a reversal is EN off, a dead time, REV, EN on. So a
level change costs this many relay operations (one operation = one change of one relay's
contact state, pick-up or drop-out):

    0 -> +1: EN 1            +1 -> 0: EN 1
    0 -> -1: EN 1, REV 1     -1 -> 0: EN 1, REV 1
    +1 <-> -1: EN 2, REV 1

A datasheet's "operation" is often a make-and-break cycle, which is two of these; counting
every contact change is the conservative reading (the projected life is then at least what
is printed). The old "relay switches" figure counted level changes (each line above as 1).

Pure, I/O-free: the model's relay bank, the emulated firmware, the console and the .tlog
analyses all count with these functions.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from rov_hil.core.jit import jitable

THRUSTER_LETTERS = ("P", "S", "V")  # port, starboard, vertical
# The six physical relays in the order the counters travel (parameter names RLY_OPS_<name>).
RELAY_NAMES = ("P_EN", "P_REV", "S_EN", "S_REV", "V_EN", "V_REV")
OPS_PARAM_PREFIX = "RLY_OPS_"
OPS_PARAMS = tuple(OPS_PARAM_PREFIX + n for n in RELAY_NAMES)

DEFAULT_RATED_OPERATIONS = 100_000  # a small relay switching a bilge-pump motor
DEFAULT_TARGET_LIFE_H = 10.0  # flight hours the relays should last at the controllers' rate
WARN_LIFE_H = DEFAULT_TARGET_LIFE_H


@jitable
def relay_states(level: int) -> tuple[int, int]:
    """(EN, REV) contact states for a thruster level -1, 0 or +1."""
    if level > 0:
        return 1, 0
    if level < 0:
        return 1, 1
    return 0, 0


@jitable
def transition_ops(before: int, after: int) -> tuple[int, int]:
    """(EN operations, REV operations) of a level change, in the board's safe sequence."""
    en0, rev0 = relay_states(before)
    en1, rev1 = relay_states(after)
    if rev0 != rev1:
        # REV may only move with EN low: EN drops first (if high) and picks up after (if wanted).
        return en0 + en1, 1
    return int(en0 != en1), 0


@dataclass(frozen=True)
class RelayBudget:
    """How long the relays must last: rated operations per relay and a target life.

    `priority` says what wins when tracking and wear conflict: "wear" (the relay bank refuses
    a switch-on the relay's budget cannot pay for; switching off is always allowed) or
    "tracking" (every switch the controller asks for is made; the cost is only reported).
    """

    enable_rated_ops: float = DEFAULT_RATED_OPERATIONS
    reverse_rated_ops: float = DEFAULT_RATED_OPERATIONS
    target_life_h: float = DEFAULT_TARGET_LIFE_H
    priority: str = "wear"

    def allowed_per_min(self, relay: str) -> float:
        """Operations per minute a relay may make and still last target_life_h."""
        rated = self.reverse_rated_ops if relay.endswith("REV") else self.enable_rated_ops
        return rated / (self.target_life_h * 60.0)

    @property
    def enable_per_min(self) -> float:
        return self.allowed_per_min("P_EN")

    def rated(self, relay: str) -> float:
        return self.reverse_rated_ops if relay.endswith("REV") else self.enable_rated_ops


@dataclass(frozen=True)
class WearReport:
    """Operations per physical relay over a stretch of flight, and the life that rate gives."""

    ops: dict[str, int]
    seconds: float
    level_changes: int = 0  # the old figure, per thruster level change
    budget: RelayBudget = RelayBudget()

    @property
    def total_ops(self) -> int:
        return sum(self.ops.values())

    def per_min(self, relay: str | None = None) -> float:
        n = self.total_ops if relay is None else self.ops.get(relay, 0)
        return n / self.seconds * 60.0 if self.seconds > 0 else 0.0

    @property
    def level_changes_per_min(self) -> float:
        return self.level_changes / self.seconds * 60.0 if self.seconds > 0 else 0.0

    def life_h(self, relay: str) -> float:
        """Flight hours until the relay reaches its rated operations at this rate."""
        return projected_life_h(self.budget.rated(relay), self.per_min(relay))

    @property
    def worst_relay(self) -> str:
        return min(RELAY_NAMES, key=self.life_h)

    @property
    def min_life_h(self) -> float:
        return self.life_h(self.worst_relay)

    def lines(self) -> list[str]:
        """Plain lines for a report: totals, then each relay's rate and life."""
        out = [f"relay operations: {self.total_ops} in {self.seconds:.0f} s ({self.per_min():.0f} per minute, "
               f"all six relays; {self.level_changes_per_min:.0f} thruster level changes per minute)"]
        for r in RELAY_NAMES:
            out.append(f"  {r:<5} {self.ops.get(r, 0):6d} ops  {self.per_min(r):6.1f}/min  "
                       f"life {format_life_h(self.life_h(r))}")
        worst = self.worst_relay
        out.append(f"shortest projected relay life: {format_life_h(self.life_h(worst))} ({worst}, rated "
                   f"{self.budget.rated(worst):.0f} operations)")
        return out


    def as_json(self) -> dict:
        """The report's `relay_wear` object (report.json of `hil diagnose`)."""
        life = {r: (None if math.isinf(self.life_h(r)) else round(self.life_h(r), 2)) for r in RELAY_NAMES}
        return {
            "definition": "operations of the six physical relays (ENABLE and REVERSE per thruster); "
                          "level_changes is the thruster-level figure",
            "seconds": round(self.seconds, 2),
            "operations": dict(self.ops),
            "operations_per_min": {r: round(self.per_min(r), 2) for r in RELAY_NAMES},
            "total_per_min": round(self.per_min(), 2),
            "level_changes": self.level_changes,
            "level_changes_per_min": round(self.level_changes_per_min, 2),
            "rated_operations": {r: self.budget.rated(r) for r in RELAY_NAMES},
            "projected_life_h": life,
            "shortest_life_relay": self.worst_relay,
            "target_life_h": self.budget.target_life_h,
        }

    def markdown(self) -> list[str]:
        """A report section: a table of each relay's operations, rate and projected life."""
        out = ["## Relay wear\n",
               f"Over {self.seconds:.0f} s of SERVO_OUTPUT_RAW: **{self.total_ops}** operations of the six physical "
               f"relays ({self.per_min():.0f} per minute; {self.level_changes_per_min:.0f} thruster level changes "
               "per minute). An operation is one change of one relay's contacts; a thruster's level change "
               "costs one to three (a reversal: ENABLE off, REVERSE, ENABLE on).\n",
               "| relay | operations | per minute | rated | projected life |", "|---|---|---|---|---|"]
        for r in RELAY_NAMES:
            out.append(f"| {r} | {self.ops.get(r, 0)} | {self.per_min(r):.1f} | {self.budget.rated(r):.0f} | "
                       f"{format_life_h(self.life_h(r))} |")
        worst = self.worst_relay
        verdict = ("within" if self.life_h(worst) >= self.budget.target_life_h else "**short of**")
        out.append(f"\nAt this rate {worst} wears out first, in {format_life_h(self.life_h(worst))} of such flying: "
                   f"{verdict} the vehicle's target of {self.budget.target_life_h:g} h.\n")
        return out


def projected_life_h(rated_ops: float, ops_per_min: float) -> float:
    """Hours until rated_ops at ops_per_min (inf when the relay does not switch)."""
    if ops_per_min <= 0:
        return math.inf
    return rated_ops / (ops_per_min * 60.0)


def format_life_h(hours: float) -> str:
    if math.isinf(hours):
        return "unlimited"
    if hours >= 1000:
        return f"{hours:,.0f} h"
    if hours >= 10:
        return f"{hours:.0f} h"
    if hours >= 1:
        return f"{hours:.1f} h"
    return f"{hours * 60:.0f} min"


def count_ops(levels: Iterable[Sequence[int]]) -> tuple[dict[str, int], int]:
    """Operations per relay and level changes of a sequence of thruster level tuples."""
    ops = dict.fromkeys(RELAY_NAMES, 0)
    changes = 0
    prev: Sequence[int] | None = None
    for row in levels:
        row = tuple(int(x) for x in row)
        if prev is not None:
            for letter, a, b in zip(THRUSTER_LETTERS, prev, row):
                if a != b:
                    changes += 1
                    en, rev = transition_ops(a, b)
                    ops[f"{letter}_EN"] += en
                    ops[f"{letter}_REV"] += rev
        prev = row
    return ops, changes


def wear_from_levels(t_s: Sequence[float], levels: Iterable[Sequence[int]],
                     budget: RelayBudget | None = None) -> WearReport:
    """WearReport of a recorded series of thruster levels (SERVO_OUTPUT_RAW in a .tlog)."""
    ops, changes = count_ops(levels)
    t = list(t_s)
    seconds = float(t[-1] - t[0]) if len(t) >= 2 else 0.0
    return WearReport(ops, seconds, changes, budget or RelayBudget())


__all__ = [
    "DEFAULT_RATED_OPERATIONS",
    "DEFAULT_TARGET_LIFE_H",
    "OPS_PARAMS",
    "OPS_PARAM_PREFIX",
    "RELAY_NAMES",
    "THRUSTER_LETTERS",
    "WARN_LIFE_H",
    "RelayBudget",
    "WearReport",
    "WearTracker",
    "count_ops",
    "format_life_h",
    "projected_life_h",
    "relay_states",
    "transition_ops",
    "wear_from_levels",
]


class WearTracker:
    """Relay operations and their recent rate, folded from thruster levels as they arrive.

    The console feeds it every SERVO_OUTPUT_RAW (vehicle clock, levels); the vehicle's own
    lifetime counters (RLY_OPS_* parameters) are added as `lifetime` when read. The rate
    is taken over the last `window_s` seconds of vehicle time, so a burst shows at once and
    a quiet minute lets it fall.
    """

    def __init__(self, window_s: float = 60.0, budget: RelayBudget | None = None) -> None:
        self.window_s = window_s
        self.budget = budget or RelayBudget()
        self.ops = dict.fromkeys(RELAY_NAMES, 0)  # since the tracker started, from the levels seen
        self.lifetime: dict[str, int] | None = None  # the vehicle's counters, when read
        self._events: deque[tuple[float, str, int]] = deque()  # (t, relay, ops) within the window
        self._in_window = dict.fromkeys(RELAY_NAMES, 0)
        self._ops_at_read: dict[str, int] = {}
        self._last: tuple[int, ...] | None = None
        self._t_first: float | None = None
        self._t_last: float | None = None

    def levels(self, t_s: float, levels: Sequence[int]) -> None:
        row = tuple(int(x) for x in levels[:3])
        if self._t_last is not None and t_s < self._t_last - 1.0:
            self._events.clear()  # the vehicle clock restarted (a reboot): rates start afresh
            self._in_window = dict.fromkeys(RELAY_NAMES, 0)
            self._t_first = None
        if self._t_first is None:
            self._t_first = t_s
        self._t_last = t_s
        if self._last is not None:
            for letter, a, b in zip(THRUSTER_LETTERS, self._last, row):
                if a != b:
                    en, rev = transition_ops(a, b)
                    for relay, n in ((f"{letter}_EN", en), (f"{letter}_REV", rev)):
                        if n:
                            self.ops[relay] += n
                            self._events.append((t_s, relay, n))
                            self._in_window[relay] += n
        self._last = row
        cutoff = t_s - self.window_s
        while self._events and self._events[0][0] < cutoff:
            _, relay, n = self._events.popleft()
            self._in_window[relay] -= n

    def set_lifetime(self, relay: str, ops: float) -> None:
        """The vehicle's lifetime count of a relay (RLY_OPS_*), as read now."""
        if relay in RELAY_NAMES and math.isfinite(ops) and ops >= 0:
            self.lifetime = dict(self.lifetime or dict.fromkeys(RELAY_NAMES, 0))
            self.lifetime[relay] = int(ops)
            self._ops_at_read[relay] = self.ops[relay]

    def lifetime_counts(self) -> dict[str, int]:
        """Lifetime counts now: the last read plus what was seen since (the tracker's counts
        when the vehicle's were never read)."""
        if self.lifetime is None:
            return dict(self.ops)
        return {r: self.lifetime[r] + self.ops[r] - self._ops_at_read.get(r, self.ops[r]) for r in RELAY_NAMES}

    def per_min(self, relay: str) -> float:
        """Operations per minute of one relay over the window (or since the first sample)."""
        if self._t_first is None or self._t_last is None:
            return 0.0
        span = min(self.window_s, self._t_last - self._t_first)
        if span < 5.0:
            return 0.0  # too short to call a rate
        return self._in_window[relay] / span * 60.0

    def life_h(self, relay: str) -> float:
        """Hours of flight left on this relay at the current rate (rated minus lifetime count)."""
        used = self.lifetime_counts()[relay] if self.lifetime is not None else 0
        left = max(self.budget.rated(relay) - used, 0.0)
        return projected_life_h(left, self.per_min(relay))

    def warning(self, warn_h: float | None = None) -> str | None:
        """A one-line warning when some relay would wear out within warn_h flight hours."""
        warn_h = self.budget.target_life_h if warn_h is None else warn_h
        worst = min(RELAY_NAMES, key=self.life_h)
        life = self.life_h(worst)
        if life >= warn_h:
            return None
        return (f"RELAY WEAR: {worst} at {self.per_min(worst):.0f} ops/min is worn out in {format_life_h(life)} "
                f"(< {warn_h:g} h)")
