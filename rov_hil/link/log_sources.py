"""Who is in a flight log: its senders, the vehicle among them, and what its outputs are.

A log from the world holds more than one vehicle's messages: the ground station, a
companion computer, a camera, a gimbal, perhaps a second vehicle. The vehicle is a sender
whose HEARTBEAT names an autopilot (anything but MAV_AUTOPILOT_INVALID, which ground
stations, cameras and companion computers send); of several, the one with the most
ATTITUDE messages, unless the user names a system. A log without heartbeats falls back to
the sender of the most ATTITUDE messages.

Its SERVO_OUTPUT_RAW says what drives it. ROV-LINK.md's relay vehicle reports servo1-3 at
1100, 1500 or 1900 us and nothing else; ArduSub reports its thrusters' ESC pulse widths,
anywhere from 1100 to 1900 us, on as many channels as it has thrusters (8 on a BlueROV2
Heavy), beside lights and camera tilt that hold one width.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from rov_hil.core.servo import level_to_servo_us
from rov_hil.errors import UserError
from rov_hil.link.frame_codec import enum_name
from rov_hil.telemetry import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_INVALID,
    MAV_TYPE_GCS,
    MAV_TYPE_SUBMARINE,
    Heartbeat,
)

RELAY_WIDTHS_US = frozenset(level_to_servo_us(level) for level in (-1, 0, 1))
RELAY_CHANNELS = (1, 2, 3)  # servo1 port, servo2 starboard, servo3 vertical (ROV-LINK.md)
NO_OUTPUT_US = frozenset((0, 65535))  # what a channel with nothing on it reports

_AUTOPILOT_WORDS = {0: "generic autopilot", MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot", 12: "PX4",
                    MAV_AUTOPILOT_INVALID: "no autopilot"}
_TYPE_WORDS = {MAV_TYPE_GCS: "ground station"}


def _words(enum: str, value: int, special: dict[int, str]) -> str:
    if value in special:
        return special[value]
    name = enum_name(enum, value)
    return name.removeprefix(enum + "_").replace("_", " ").lower() if name else f"{enum} {value}"


@dataclass
class Sender:
    """One (system, component) of a log: how much it sent and its first HEARTBEAT."""

    system: int
    component: int
    messages: int = 0
    attitudes: int = 0
    heartbeat: Heartbeat | None = None

    @property
    def key(self) -> tuple[int, int]:
        return (self.system, self.component)

    @property
    def is_autopilot(self) -> bool:
        hb = self.heartbeat
        return hb is not None and hb.autopilot != MAV_AUTOPILOT_INVALID and hb.type != MAV_TYPE_GCS

    @property
    def what(self) -> str:
        """'submarine, ArduPilot', 'camera', 'ground station', or 'no heartbeat'."""
        hb = self.heartbeat
        if hb is None:
            return "no heartbeat"
        kind = _words("MAV_TYPE", hb.type, _TYPE_WORDS)
        return f"{kind}, {_words('MAV_AUTOPILOT', hb.autopilot, _AUTOPILOT_WORDS)}" if self.is_autopilot else kind

    @property
    def type_words(self) -> str:
        """Its MAV_TYPE in words: 'submarine', 'ground station', 'vehicle' without a heartbeat."""
        return _words("MAV_TYPE", self.heartbeat.type, _TYPE_WORDS) if self.heartbeat is not None else "vehicle"

    @property
    def kind(self) -> str:
        """What kind of vehicle its HEARTBEAT says it is: 'ArduSub submarine' (ArduPilot's
        submarine), else its type: 'submarine'."""
        hb = self.heartbeat
        if hb is not None and hb.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == MAV_TYPE_SUBMARINE:
            return "ArduSub submarine"
        return self.type_words

    @property
    def name(self) -> str:
        """The vehicle in a sentence: 'an ArduSub submarine', 'a submarine'."""
        return f"{'an' if self.kind[0] in 'AEIOUaeiou' else 'a'} {self.kind}"


@dataclass
class VehiclePick:
    """The sender taken for the vehicle, and why."""

    vehicle: Sender | None
    senders: list[Sender] = field(default_factory=list)
    reason: str = ""
    others: list[int] = field(default_factory=list)  # systems of the other autopilots

    def senders_line(self) -> str:
        return ", ".join(f"{s.system}/{s.component} {s.what}" for s in sorted(self.senders, key=lambda s: s.key))


def pick_vehicle(senders: dict[tuple[int, int], Sender], system: int | None, source: str) -> VehiclePick:
    """The vehicle of a log (see the module's notes); a one-line UserError when `system`
    names no sender of the log."""
    everyone = list(senders.values())
    autopilots = [s for s in everyone if s.is_autopilot]
    if system is not None:
        pool = [s for s in autopilots if s.system == system] or [s for s in everyone if s.system == system]
        if not pool:
            systems = sorted({s.system for s in everyone})
            raise UserError(f"{source}: no system {system} in this log (its systems: "
                            f"{', '.join(map(str, systems)) or 'none'})")
        reason = f"system {system}, as asked"
    elif autopilots:
        pool = autopilots
        reason = "the only autopilot in the log" if len(autopilots) == 1 else "the autopilot with the most ATTITUDE"
    else:
        pool = [s for s in everyone if s.attitudes]
        reason = "no autopilot heartbeat: the sender of the most ATTITUDE"
    if not pool:
        return VehiclePick(None, everyone, "nothing in the log sends ATTITUDE or an autopilot heartbeat")
    best = max(pool, key=lambda s: (s.attitudes, s.messages, -s.system, -s.component))
    others = sorted({s.system for s in autopilots if s.system != best.system})
    return VehiclePick(best, everyone, reason, others)


def _channel_list(channels: list[int]) -> str:
    """[1, 2, 3, 4, 12, 13] -> 'servo1-4, 12, 13'."""
    runs: list[list[int]] = []
    for c in channels:
        if runs and c == runs[-1][-1] + 1:
            runs[-1].append(c)
        else:
            runs.append([c])
    text = ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in runs)
    return f"servo{text}"


@dataclass(frozen=True)
class Outputs:
    """What a vehicle's SERVO_OUTPUT_RAW carried over a log (channels are 1-based)."""

    samples: int
    rate_hz: float
    moving: tuple[int, ...] = ()  # channels whose width changed
    held: tuple[tuple[int, int], ...] = ()  # (channel, its one width)
    thrusters: tuple[int, ...] = ()  # the channels taken for thrusters
    thrusters_by: str = ""  # how they were told apart
    low_us: int = 0  # the narrowest and widest pulse on the thruster channels
    high_us: int = 0
    relay_widths_only: bool = False  # every width carried is 1100, 1500 or 1900 us

    @property
    def channels(self) -> tuple[int, ...]:
        return tuple(sorted(self.moving + tuple(c for c, _ in self.held)))

    @property
    def relays(self) -> bool:
        """Whether these are ROV-LINK.md's relay outputs: servo1-3 at the three widths only."""
        return self.samples > 0 and self.relay_widths_only and set(self.channels) <= set(RELAY_CHANNELS)

    def drive(self) -> str:
        """What drives the vehicle, in a few words: 'relays on servo1-3', '8 thrusters on
        ESCs (servo1-8 at 1300-1723 us)'."""
        if self.relays:
            return f"relays on {_channel_list(list(self.channels))}"
        if self.thrusters:
            return (f"{len(self.thrusters)} thrusters on ESCs ({_channel_list(list(self.thrusters))} at "
                    f"{self.low_us}-{self.high_us} us)")
        return f"outputs on {_channel_list(list(self.channels))}" if self.channels else "no outputs"

    def describe(self) -> str:
        if not self.samples:
            return "no SERVO_OUTPUT_RAW"
        rate = f"SERVO_OUTPUT_RAW at {self.rate_hz:.1f} Hz"
        if self.relays:
            return f"relays on {_channel_list(list(self.channels))} (1100, 1500, 1900 us only); {rate}"
        parts = []
        if self.thrusters:
            parts.append(f"{len(self.thrusters)} thrusters on {_channel_list(list(self.thrusters))} "
                         f"(by {self.thrusters_by}) at {self.low_us}-{self.high_us} us: continuous, on ESCs, "
                         "not relays")
        others = [c for c in self.moving if c not in self.thrusters]
        if others:
            parts.append(f"{_channel_list(others)} move")
        held = [(c, w) for c, w in self.held if c not in self.thrusters]
        if held:
            parts.append(f"{_channel_list([c for c, _ in held])} held at {', '.join(str(w) for _, w in held)} us")
        return "; ".join(parts or ["no channel carries a pulse"]) + f"; {rate}"


# ArduPilot's SERVOn_FUNCTION numbers of Motor1-8 and Motor9-12
MOTOR_FUNCTIONS = frozenset(range(33, 41)) | frozenset(range(82, 86))


def outputs_of(t_s: np.ndarray, widths: list[Counter], functions: dict[int, int] | None = None) -> Outputs:
    """Outputs from SERVO_OUTPUT_RAW: the sample times (n,) and, per channel (servo1 first),
    how often each pulse width came. functions: the vehicle's SERVOn_FUNCTION parameters
    where the log holds them (ArduPilot's motors are 33-40 and 82-85); without them, the
    moving channels that rest at the 1500 us neutral (their commonest width) are taken for
    thrusters: reversible ESCs rest there, lights rest at 1100."""
    n = len(t_s)
    if n == 0:
        return Outputs(0, 0.0)
    rate = (n - 1) / float(t_s[-1] - t_s[0]) if n > 1 and t_s[-1] > t_s[0] else 0.0
    live = {c: counts for c, counts in enumerate(widths, start=1) if counts}
    held = tuple((c, next(iter(counts))) for c, counts in live.items() if len(counts) == 1)
    moving = tuple(c for c, counts in live.items() if len(counts) > 1)
    relay_only = bool(live) and all(set(counts) <= RELAY_WIDTHS_US for counts in live.values())
    if functions:
        thrusters, by = [c for c in live if functions.get(c) in MOTOR_FUNCTIONS], "SERVOn_FUNCTION"
    else:
        neutral = level_to_servo_us(0)
        thrusters = [c for c in moving if live[c].most_common(1)[0][0] == neutral]
        by = f"their {neutral} us neutral"
    seen = [w for c in thrusters for w in live[c]]
    return Outputs(n, rate, moving, held, tuple(thrusters), by, min(seen, default=0), max(seen, default=0),
                   relay_only)
