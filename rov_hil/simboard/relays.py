"""The relay pins of the reference board (PORTA), decoded, and the contact-safety rules.

Bits (firmware/INTERFACE.md): PA0 port ENABLE, PA1 port REVERSE, PA2 starboard ENABLE,
PA3 starboard REVERSE, PA4 vertical ENABLE, PA5 vertical REVERSE, PA6 lights. A thruster
is off with ENABLE low, forward with ENABLE high and REVERSE low, reverse with both high.

check_contacts() is the contacts' safety contract over a recorded pin trace: REVERSE
never changes while its ENABLE is high, and a REVERSE change happens only after ENABLE has
been low for the dead time (>= 20 ms).
"""

from __future__ import annotations

from dataclasses import dataclass

THRUSTERS = ("port", "starboard", "vertical")
LIGHTS_BIT = 6
DEAD_TIME_US = 20_000


def enable_bit(i: int) -> int:
    return 1 << (2 * i)


def reverse_bit(i: int) -> int:
    return 1 << (2 * i + 1)


def levels_from_pins(pins: int) -> tuple[int, int, int]:
    """Thruster levels (-1, 0, +1) the pins drive: what the motors do."""
    out = []
    for i in range(3):
        if not pins & enable_bit(i):
            out.append(0)
        else:
            out.append(-1 if pins & reverse_bit(i) else 1)
    return tuple(out)  # type: ignore[return-value]


def lights_on(pins: int) -> bool:
    return bool(pins & (1 << LIGHTS_BIT))


@dataclass(frozen=True)
class PinEvent:
    """The driven PORTA levels changed at t_us of the emulated board's clock (from power-on)."""

    t_us: int
    pins: int
    wall_s: float  # time.monotonic() when the launcher read the event

    @property
    def levels(self) -> tuple[int, int, int]:
        return levels_from_pins(self.pins)


@dataclass(frozen=True)
class ContactViolation:
    t_us: int
    thruster: str
    what: str

    def __str__(self) -> str:
        return f"{self.t_us} us {self.thruster}: {self.what}"


def check_contacts(events: list[PinEvent], dead_time_us: int = DEAD_TIME_US,
                   resets_us: frozenset[int] | set[int] = frozenset()) -> list[ContactViolation]:
    """Every breach of the reversal rules in a pin trace (empty when the trace is safe).

    A REVERSE change needs its ENABLE low before and after the write, and low for at
    least dead_time_us before it. Two pins of one thruster changing in one write count
    as a REVERSE change with ENABLE high (the write is not ordered on the contacts).
    A chip reset (times in resets_us) releases every pin at once; that is the hardware's
    doing, not the firmware's, and is not counted."""
    bad: list[ContactViolation] = []
    prev = 0
    enable_low_since = [0, 0, 0]  # reset: every pin low from t = 0
    for ev in events:
        changed = prev ^ ev.pins
        if ev.pins == 0 and ev.t_us in resets_us:
            prev = 0
            enable_low_since = [ev.t_us] * 3
            continue
        for i, name in enumerate(THRUSTERS):
            en, rev = enable_bit(i), reverse_bit(i)
            if changed & rev:
                if (prev & en) or (ev.pins & en):
                    bad.append(ContactViolation(ev.t_us, name, "REVERSE changed with ENABLE high"))
                elif ev.t_us - enable_low_since[i] < dead_time_us:
                    bad.append(ContactViolation(
                        ev.t_us, name, f"REVERSE changed {ev.t_us - enable_low_since[i]} us after ENABLE went low "
                                       f"(dead time {dead_time_us} us)"))
            if changed & en and not ev.pins & en:
                enable_low_since[i] = ev.t_us
        prev = ev.pins
    return bad
