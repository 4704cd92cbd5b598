"""A flight's log as the ground really receives it: records lost, gaps, a reboot, a crowded
link, a coarse actuator stream. Post-processing of a .tlog written by `hil sim`: the physics
flown is untouched, only what reaches the log changes, so a diagnosis of the messy log can be
held against the same flight's tidy one.

- **Lost records**: each of the vehicle's records is lost with a probability (a noisy radio
  or a tether modem dropping frames); the MAVLink sequence numbers keep their holes.
- **Gaps**: nothing of the vehicle arrives for a while (the tether's connector, a modem
  retraining), on the vehicle clock.
- **A reboot**: the board goes silent for `reboot_s` (the watchdog, a brown-out), then its
  boot clock starts again from `boot_clock_s`; the vehicle itself flew on, so the two flights
  of the file continue one another.
- **A crowded link**: a ground station's heartbeat, a companion computer on the vehicle's
  own system id (another component) sending its own ATTITUDE, and another vehicle on system
  2 reporting a different flight of its own, all interleaved with the vehicle's records.
- **A coarse actuator stream**: SERVO_OUTPUT_RAW only at `servo_rate_hz` (not at every relay
  change, as some firmwares send it), each record carrying the levels in force at its tick.
"""

from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass, field
from pathlib import Path

from rov_hil.link.frame_codec import Codec
from rov_hil.link.tlog import TlogWriter, read_tlog
from rov_hil.telemetry import (
    MAV_AUTOPILOT_GENERIC,
    MAV_STATE_ACTIVE,
    MAV_TYPE_SUBMARINE,
    VEHICLE_COMPONENT,
    VEHICLE_SYSTEM,
    Attitude,
    Heartbeat,
    ServoOutputRaw,
)

GCS = (255, 190)  # a ground station (QGroundControl's ids)
COMPANION = (VEHICLE_SYSTEM, 191)  # a companion computer on the vehicle's own system
OTHER_VEHICLE = (2, VEHICLE_COMPONENT)  # a second vehicle on the link
VEHICLE = (VEHICLE_SYSTEM, VEHICLE_COMPONENT)
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_TYPE_ONBOARD_CONTROLLER = 18


@dataclass(frozen=True)
class Mess:
    """What happens to a flight's log on its way to the ground (the defaults: nothing)."""

    lose_fraction: float = 0.0  # each vehicle record lost with this probability
    gaps: tuple[tuple[float, float], ...] = ()  # (start_s, length_s) on the vehicle clock: nothing arrives
    reboot_at_s: float | None = None  # the board reboots here (vehicle clock)...
    reboot_s: float = 2.0  # ...is silent this long...
    boot_clock_s: float = 0.5  # ...and its clock reads this at its first record after
    crowd: bool = False  # a ground station, a companion computer and another vehicle share the link
    servo_rate_hz: float | None = None  # SERVO_OUTPUT_RAW at this rate only (None: as flown)
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.lose_fraction < 1.0:
            raise ValueError(f"lose_fraction must be in [0, 1), got {self.lose_fraction}")
        if any(length <= 0 for _, length in self.gaps):
            raise ValueError("a gap must last longer than 0 s")
        if self.servo_rate_hz is not None and not self.servo_rate_hz > 0:
            raise ValueError(f"servo_rate_hz must be above 0, got {self.servo_rate_hz}")


@dataclass
class MessReport:
    """What the post-processing did: records in and out per message, and where."""

    kept: dict[str, int] = field(default_factory=dict)
    lost: dict[str, int] = field(default_factory=dict)  # at random, per message
    in_gaps: int = 0
    in_reboot: int = 0
    added: dict[str, int] = field(default_factory=dict)  # other senders' records, per sender


def _vehicle_time_s(rec, last_s: float) -> float:
    if hasattr(rec, "time_boot_ms"):
        return rec.time_boot_ms / 1000.0
    if hasattr(rec, "time_usec"):
        return rec.time_usec / 1e6
    return last_s


def _retimed(rec, shift_s: float):
    """The record with its vehicle clock moved by shift_s (records without a clock unchanged)."""
    if hasattr(rec, "time_boot_ms"):
        return dataclasses.replace(rec, time_boot_ms=max(0, int(round(rec.time_boot_ms + 1000.0 * shift_s))))
    if hasattr(rec, "time_usec"):
        return dataclasses.replace(rec, time_usec=max(0, int(round(rec.time_usec + 1e6 * shift_s))))
    return rec


def mess_up(path: str | Path, mess: Mess, out: str | Path | None = None) -> MessReport:
    """Rewrite the .tlog at `path` (or into `out`) as `mess` says; returns what was done.
    Every record is encoded again, each sender's in its own sequence: a lost record leaves
    its hole in the sequence numbers, and the board's sequence starts again at a reboot."""
    path = Path(path)
    out = Path(out) if out is not None else path
    rng = random.Random(mess.seed)
    rows = []  # (vehicle time s, wall usec, sender, record)
    last = 0.0
    for e in read_tlog(path):
        sender = (e.frame.src_system, e.frame.src_component)
        if sender == VEHICLE:
            last = _vehicle_time_s(e.frame.record, last)
        rows.append((last, e.t_wall_usec, sender, e.frame.record))
    if mess.servo_rate_hz is not None:
        rows = _coarse_servo(rows, mess.servo_rate_hz)
    report = MessReport()
    reboot_end = None if mess.reboot_at_s is None else mess.reboot_at_s + mess.reboot_s
    kept = []  # (wall usec, sender, record)
    sent = []  # every record the vehicle sent, kept or not: (record, kept, after the reboot)
    for t, wall, sender, rec in rows:
        if sender != VEHICLE:
            kept.append((wall, sender, rec))
            continue
        name = type(rec).__name__
        rebooted = reboot_end is not None and t >= reboot_end
        if reboot_end is not None and mess.reboot_at_s <= t < reboot_end:
            report.in_reboot += 1  # the board is down: it sends nothing
            continue
        if rebooted:
            rec = _retimed(rec, mess.boot_clock_s - reboot_end)
        if any(a <= t < a + length for a, length in mess.gaps):
            report.in_gaps += 1
            sent.append((rec, False, rebooted))
            continue
        if mess.lose_fraction and rng.random() < mess.lose_fraction:
            report.lost[name] = report.lost.get(name, 0) + 1
            sent.append((rec, False, rebooted))
            continue
        report.kept[name] = report.kept.get(name, 0) + 1
        sent.append((rec, True, rebooted))
        kept.append((wall, sender, rec))
    if mess.crowd:
        kept = _crowded(kept, rng, report)
    # The vehicle's frames in its own sequence (lost ones encoded too, so their numbers go).
    board = {False: Codec(*VEHICLE), True: Codec(*VEHICLE)}
    frames = [board[rebooted].encode(rec) for rec, _, rebooted in sent]
    vehicle_frames = iter(raw for raw, (_, ok, _) in zip(frames, sent) if ok)
    codecs: dict[tuple[int, int], Codec] = {}
    out.unlink(missing_ok=True)  # the writer appends: a messy log replaces, never extends, the file
    with TlogWriter(out) as log:
        for wall, sender, rec in kept:
            if sender == VEHICLE:
                log.write(next(vehicle_frames), wall)
            else:
                log.write(codecs.setdefault(sender, Codec(*sender)).encode(rec), wall)
    return report


def _coarse_servo(rows: list, rate_hz: float) -> list:
    """The vehicle's SERVO_OUTPUT_RAW replaced by one record per tick of `rate_hz`, carrying
    the levels of the last record at or before the tick (the firmware's periodic stream)."""
    period = 1.0 / rate_hz
    out, servo, next_tick = [], None, None
    for t, wall, sender, rec in rows:
        if sender == VEHICLE and isinstance(rec, ServoOutputRaw):
            if next_tick is None:
                next_tick = math.ceil(t / period) * period
            while servo is not None and next_tick < t:
                out.append((next_tick, wall, sender, dataclasses.replace(servo, time_usec=int(round(next_tick * 1e6)))))
                next_tick += period
            servo = rec
            continue
        out.append((t, wall, sender, rec))
    return out


def _crowded(rows: list, rng: random.Random, report: MessReport) -> list:
    """The vehicle's records with a ground station, a companion computer and another
    vehicle interleaved (each on its own clock and ids)."""
    out = []
    last_beat = None
    other_clock_s = rng.uniform(30.0, 300.0)  # the other vehicle booted earlier

    def add(who: str, sender: tuple[int, int], wall: int, rec) -> None:
        out.append((wall, sender, rec))
        report.added[who] = report.added.get(who, 0) + 1

    for wall, sender, rec in rows:
        out.append((wall, sender, rec))
        if sender != VEHICLE:
            continue
        if last_beat is None or wall - last_beat >= 1_000_000:
            last_beat = wall
            add("ground station 255/190", GCS, wall,
                Heartbeat(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE))
            add("companion 1/191", COMPANION, wall,
                Heartbeat(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE))
        if isinstance(rec, Attitude):
            # The companion's own attitude estimate (its IMU, mounted differently).
            add("companion 1/191", COMPANION, wall, dataclasses.replace(rec, roll_rad=rec.roll_rad + 0.05,
                                                                         yaw_rad=-rec.yaw_rad))
        # The other vehicle's flight: this one turned, mirrored and on its own clock.
        other = _retimed(rec, other_clock_s)
        if isinstance(other, Attitude):
            other = dataclasses.replace(other, yaw_rad=math.remainder(other.yaw_rad + 2.0, 2 * math.pi),
                                        pitch_rad=-other.pitch_rad)
        elif isinstance(other, ServoOutputRaw):
            other = dataclasses.replace(other, servo_us=tuple(3000 - s if s else 0 for s in other.servo_us))
        elif isinstance(other, Heartbeat):
            other = Heartbeat(MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, other.base_mode, other.custom_mode,
                              other.system_status)
        add("vehicle 2/1", OTHER_VEHICLE, wall, other)
    return out


__all__ = ["COMPANION", "GCS", "OTHER_VEHICLE", "VEHICLE", "Mess", "MessReport", "mess_up"]
