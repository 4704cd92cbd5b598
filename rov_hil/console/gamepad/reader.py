"""Evdev events -> the pad's state -> stick demands and button presses. Pure logic, no I/O.

The kernel reports a gamepad as a stream of (type, code, value) events grouped in frames: a
frame's changes hold together and end with SYN_REPORT. SYN_DROPPED means the kernel's buffer
overflowed and events were lost: everything up to the next SYN_REPORT is discarded and the
state is read back from the device (resync()).

An axis is normalised to -1..1 with its own range from the device (EVIOCGABS: min, max), so a
pad reporting -32768..32767 and one reporting 0..255 read alike, then shaped by the mapping's
deadzone and expo. Buttons act on the press (0 -> 1); a D-pad hat is a pair of buttons.

Sticks that do not read centred when the pad appears (drift above the deadzone, or a stick
held) make the pad untrusted: every stick demand is neutral and `off_centre` says which axis
reads what, until every mapped stick is back inside its deadzone. all-stop does the same on
purpose (`require_centre()`): a stick that is still deflected must be let go before it drives.
"""

from __future__ import annotations

from dataclasses import dataclass

from rov_hil.console.gamepad.codes import EV_ABS, EV_KEY, EV_SYN, SYN_DROPPED, SYN_REPORT
from rov_hil.console.gamepad.mapping import AXIS_NAMES, Mapping


@dataclass(frozen=True)
class AxisRange:
    """An axis's range as the device reports it (evdev's AbsInfo: min, max, flat)."""

    minimum: int
    maximum: int
    flat: int = 0

    def normalise(self, value: int) -> float:
        """-1 at minimum, +1 at maximum, 0 at the middle."""
        half = (self.maximum - self.minimum) / 2.0
        if half <= 0:
            return 0.0
        x = (value - (self.minimum + half)) / half
        return -1.0 if x < -1.0 else 1.0 if x > 1.0 else x


@dataclass(frozen=True)
class StickDemand:
    """What the sticks ask for, after deadzone and expo, each in -1..1 (before the pilot gain)."""

    forward: float = 0.0
    lateral: float = 0.0
    vertical: float = 0.0
    yaw: float = 0.0

    @property
    def neutral(self) -> bool:
        return self.forward == 0 and self.lateral == 0 and self.vertical == 0 and self.yaw == 0


NEUTRAL_STICKS = StickDemand()


class GamepadReader:
    """Folds events into the pad's state. Not thread-safe on its own: the gamepad service
    feeds it from its thread and copies out under its own lock."""

    def __init__(self, mapping: Mapping, ranges: dict[int, AxisRange], values: dict[int, int] | None = None,
                 keys: set[int] | frozenset[int] = frozenset()) -> None:
        missing = [a.source for a in mapping.axes.values() if a.code not in ranges]
        if missing:
            raise ValueError(f"the device has no {', '.join(missing)}")
        self.mapping = mapping
        self.ranges = dict(ranges)
        self._values: dict[int, int] = {}
        self._keys: set[int] = set()
        self._pending: list[tuple[int, int, int]] = []
        self._dropping = False
        self.needs_resync = False
        self._centre_required = False
        self.frames = 0
        self.events = 0
        self.dropped = 0
        self.resync(values or {}, keys)
        self._centre_required = self.off_centre is not None  # drift (or a held stick) at start

    # -- input ----------------------------------------------------------------------------

    def feed(self, events) -> list[str]:
        """Events (anything with .type, .code, .value, or (type, code, value) tuples) in; the
        actions of the buttons pressed in completed frames out, in order."""
        actions: list[str] = []
        for ev in events:
            t, c, v = (ev.type, ev.code, ev.value) if hasattr(ev, "type") else ev
            self.events += 1
            if t == EV_SYN:
                if c == SYN_DROPPED:
                    self._dropping = True
                    self._pending.clear()
                    self.dropped += 1
                elif c == SYN_REPORT:
                    if self._dropping:
                        self._dropping = False
                        self.needs_resync = True  # the caller reads the device's state back
                    else:
                        actions += self._commit()
            elif not self._dropping and t in (EV_ABS, EV_KEY):
                self._pending.append((t, c, v))
        return actions

    def resync(self, values: dict[int, int], keys) -> None:
        """The device's whole state (after SYN_DROPPED, or at open): no button presses fire."""
        self._values = {c: int(v) for c, v in values.items()}
        for code, rng in self.ranges.items():
            self._values.setdefault(code, (rng.minimum + rng.maximum) // 2)
        self._keys = set(keys)
        self._pending.clear()
        self.needs_resync = False
        self._update_centre()

    def require_centre(self) -> None:
        """Ignore the sticks until every mapped one is back inside its deadzone (all-stop)."""
        self._centre_required = True
        self._update_centre()

    def _commit(self) -> list[str]:
        actions = []
        for t, c, v in self._pending:
            if t == EV_ABS:
                before = self._values.get(c, 0)
                self._values[c] = v
                actions += self._hat(c, before, v)  # nothing unless a D-pad direction is mapped
            elif t == EV_KEY:
                if v and c not in self._keys:
                    self._keys.add(c)
                    b = self.mapping.button_for(EV_KEY, c)
                    if b is not None:
                        actions.append(b.action)
                elif not v:
                    self._keys.discard(c)
        self._pending.clear()
        self.frames += 1
        self._update_centre()
        return actions

    def _hat(self, code: int, before: int, now: int) -> list[str]:
        d_before = (before > 0) - (before < 0)
        d_now = (now > 0) - (now < 0)
        if d_now == 0 or d_now == d_before:
            return []
        b = self.mapping.button_for(EV_ABS, code, d_now)
        return [b.action] if b is not None else []

    def _update_centre(self) -> None:
        if self._centre_required and self.off_centre is None:
            self._centre_required = False

    # -- output ---------------------------------------------------------------------------

    def normalised(self, demand: str) -> float:
        """The raw reading of the axis that drives `demand`, -1..1, before deadzone and expo."""
        a = self.mapping.axes.get(demand)
        if a is None:
            return 0.0
        return self.ranges[a.code].normalise(self._values.get(a.code, 0))

    @property
    def off_centre(self) -> str | None:
        """None when every mapped stick reads inside its deadzone; else which does, e.g.
        'vertical (ABS_Y) reads +0.18, deadzone 0.10'."""
        worst = None
        for name in AXIS_NAMES:
            a = self.mapping.axes.get(name)
            if a is None:
                continue
            x = self.normalised(name)
            if abs(x) > a.deadzone and (worst is None or abs(x) - a.deadzone > worst[0]):
                worst = (abs(x) - a.deadzone, f"{name} ({a.source}) reads {x:+.2f}, deadzone {a.deadzone:.2f}")
        return None if worst is None else worst[1]

    @property
    def centre_required(self) -> bool:
        """True while the sticks are ignored until they centre (drift at start, all-stop)."""
        return self._centre_required

    def sticks(self) -> StickDemand:
        if self._centre_required:
            return NEUTRAL_STICKS
        vals = {}
        for name in AXIS_NAMES:
            a = self.mapping.axes.get(name)
            vals[name] = 0.0 if a is None else a.shape(self.normalised(name))
        return StickDemand(**vals)

    @property
    def pressed(self) -> frozenset[int]:
        return frozenset(self._keys)
