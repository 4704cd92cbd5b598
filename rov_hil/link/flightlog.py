"""A recorded flight as arrays on the vehicle's clock, read from a .tlog.

Analysis uses the vehicle clock in the messages (time_boot_ms, time_usec), never the
record timestamps. Clock resets, gaps, damaged records and missing channels (no external
positioning, say) are found and reported here, so every consumer meets them the same way.
A log may hold several senders: the vehicle is picked among them (rov_hil.link.log_sources),
and what was read, who sent it and what the vehicle is are said in describe().
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rov_hil.link.log_sources import NO_OUTPUT_US, Outputs, Sender, VehiclePick, outputs_of, pick_vehicle
from rov_hil.link.tlog import TlogReading, read_tlog
from rov_hil.telemetry import (
    G_DEPTH_M_S2,
    Attitude,
    CommandLong,
    Heartbeat,
    LocalPositionNed,
    ManualControl,
    ParamValue,
    ScaledImu,
    ScaledPressure2,
    ServoOutputRaw,
    StatusText,
    SysStatus,
)

G0_M_S2 = 9.80665
USEC32_WRAP_S = 2**32 / 1e6  # a uint32 microsecond counter wraps after 4294.97 s
SERVO_CHANNELS = 16


@dataclass
class Series:
    """Samples of one channel group: t_s (n,) on the vehicle clock, values (n, k)."""

    t_s: np.ndarray
    values: np.ndarray
    names: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.t_s)

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    @classmethod
    def empty(cls, names: tuple[str, ...]) -> Series:
        return cls(np.zeros(0), np.zeros((0, len(names))), names)


@dataclass
class Flight:
    """Everything a diagnosis or a replay needs from a .tlog."""

    source: str
    attitude: Series  # roll, pitch, yaw [rad], p, q, r [rad/s]
    imu: Series  # ax, ay, az [m/s^2], gx, gy, gz [rad/s]
    depth: Series  # depth_m
    position: Series | None  # x, y, z [m], vx, vy, vz [m/s] (NED), None when never reported
    servo: Series  # port, starboard, vertical relay levels (-1, 0, 1)
    supply: Series  # voltage_V
    armed: Series  # armed (0/1), custom_mode
    status_texts: list[tuple[float, int, str]] = field(default_factory=list)
    gcs_commands: int = 0
    reading: TlogReading = field(default_factory=TlogReading)
    clock_resets_s: list[float] = field(default_factory=list)
    gaps: list[tuple[float, float]] = field(default_factory=list)  # (start, end) on the vehicle clock
    pick: VehiclePick = field(default_factory=lambda: VehiclePick(None))
    outputs: Outputs = field(default_factory=lambda: Outputs(0, 0.0))

    @property
    def duration_s(self) -> float:
        return float(self.attitude.t_s[-1] - self.attitude.t_s[0]) if len(self.attitude) else 0.0

    @property
    def vehicle(self) -> Sender | None:
        return self.pick.vehicle

    @property
    def relay_outputs(self) -> bool:
        """Whether the vehicle's outputs are ROV-LINK.md's relays (False without any)."""
        return self.outputs.relays

    @property
    def other_outputs(self) -> bool:
        """Whether the vehicle's outputs are known and are not ROV-LINK.md's relays (an ArduSub
        ROV's ESCs, say)."""
        return bool(self.outputs.samples) and not self.outputs.relays

    def problems(self) -> list[str]:
        """Plain-language notes on what is missing or damaged (empty when all is well)."""
        notes = []
        if not self.reading.clean:
            notes.append(f"log damaged: {self.reading.summary()}; read around the damage")
        if self.position is None:
            notes.append("no LOCAL_POSITION_NED: horizontal position and velocity not measured")
        if len(self.attitude) == 0:
            notes.append("no ATTITUDE messages")
        if len(self.servo) == 0:
            notes.append("no SERVO_OUTPUT_RAW: thruster states unknown")
        if len(self.depth) == 0:
            notes.append("no SCALED_PRESSURE2: depth not measured")
        for t in self.clock_resets_s:
            notes.append(f"vehicle clock reset at {t:.1f} s (board rebooted?)")
        for a, b in self.gaps:
            notes.append(f"telemetry gap from {a:.1f} s to {b:.1f} s")
        return notes

    def describe(self) -> list[str]:
        """What was read, who sent it, and which sender is the vehicle: one line each."""
        lines = [f"read {self.reading.read_line()}"]
        lines += self.reading.skipped_lines()
        if self.pick.senders:
            lines.append(f"senders: {self.pick.senders_line()}")
        v = self.vehicle
        if v is None:
            lines.append(f"no vehicle found ({self.pick.reason})")
            return lines
        # A vehicle on ROV-LINK.md's relays is this project's kind, whatever autopilot it names.
        who = f"a {v.type_words} on relays" if self.relay_outputs else v.name
        line = f"the vehicle: {v.system}/{v.component}, {who} ({self.pick.reason}); outputs: {self.outputs.describe()}"
        if self.pick.others:
            line += f"; other vehicles: system {', '.join(map(str, self.pick.others))} (choose with --system N)"
        lines.append(line)
        return lines


class _Clock:
    """Makes a vehicle clock monotonic across reboots, remembering where it reset."""

    def __init__(self) -> None:
        self.offset_s = 0.0
        self.last_raw_s: float | None = None
        self.last_s = 0.0
        self.resets: list[float] = []

    def __call__(self, raw_s: float) -> float:
        if self.last_raw_s is not None and raw_s < self.last_raw_s - 1.0:
            # A reboot: continue after the last time seen, with a 1 s gap as a marker.
            self.offset_s = self.last_s + 1.0 - raw_s
            self.resets.append(self.last_s + 1.0)
        self.last_raw_s = raw_s
        t = raw_s + self.offset_s
        self.last_s = max(self.last_s, t)
        return t


class _Rows:
    """One sender's rows, on its own clock, until the vehicle is picked."""

    def __init__(self) -> None:
        self.clock = _Clock()
        self.last_t = 0.0
        self.att: list = []
        self.imu: list = []
        self.dep: list = []
        self.pos: list = []
        self.srv: list = []
        self.sup: list = []
        self.arm: list = []
        self.texts: list[tuple[float, int, str]] = []
        self.commands = 0  # MANUAL_CONTROL and COMMAND_LONG: what a ground station sends
        self.widths = [Counter() for _ in range(SERVO_CHANNELS)]  # per channel: pulse width -> times seen
        self.servo_functions: dict[int, int] = {}  # ArduPilot's SERVOn_FUNCTION, where logged

    def add(self, rec) -> None:
        clock = self.clock
        if isinstance(rec, Attitude):
            t = self.last_t = clock(rec.time_boot_ms / 1000.0)
            self.att.append((t, rec.roll_rad, rec.pitch_rad, rec.yaw_rad,
                             rec.rollspeed_rad_s, rec.pitchspeed_rad_s, rec.yawspeed_rad_s))
        elif isinstance(rec, ScaledImu):
            t = self.last_t = clock(rec.time_boot_ms / 1000.0)
            k = G0_M_S2 / 1000
            self.imu.append((t, rec.xacc_mG * k, rec.yacc_mG * k, rec.zacc_mG * k,
                             rec.xgyro_mrad_s / 1000, rec.ygyro_mrad_s / 1000, rec.zgyro_mrad_s / 1000))
        elif isinstance(rec, ScaledPressure2):
            t = self.last_t = clock(rec.time_boot_ms / 1000.0)
            self.dep.append((t, rec.depth_m))
        elif isinstance(rec, LocalPositionNed):
            t = self.last_t = clock(rec.time_boot_ms / 1000.0)
            self.pos.append((t, rec.x_m, rec.y_m, rec.z_m, rec.vx_m_s, rec.vy_m_s, rec.vz_m_s))
        elif isinstance(rec, ServoOutputRaw):
            # SERVO_OUTPUT_RAW.time_usec is a uint32 on the wire: it wraps every 71.6 min.
            # Unwrap it against the millisecond clock of the other messages.
            raw_s = rec.time_usec / 1e6
            if clock.last_raw_s is not None:
                raw_s += round((clock.last_raw_s - raw_s) / USEC32_WRAP_S) * USEC32_WRAP_S
            t = self.last_t = clock(raw_s)
            self.srv.append((t, *rec.levels))
            for counts, width in zip(self.widths, rec.servo_us):
                if width not in NO_OUTPUT_US:
                    counts[width] += 1
        elif isinstance(rec, SysStatus):
            self.sup.append((self.last_t, rec.voltage_V))
        elif isinstance(rec, Heartbeat):
            self.arm.append((self.last_t, float(rec.armed), float(rec.custom_mode)))
        elif isinstance(rec, StatusText):
            self.texts.append((self.last_t, rec.severity, rec.text))
        elif isinstance(rec, (ManualControl, CommandLong)):
            self.commands += 1
        elif isinstance(rec, ParamValue):
            name = rec.param_id
            if name.startswith("SERVO") and name.endswith("_FUNCTION") and name[5:-9].isdigit():
                self.servo_functions[int(name[5:-9])] = int(rec.value)


def _series(rows, names) -> Series:
    if not rows:
        return Series.empty(names)
    a = np.array(rows, dtype=float)
    a = a[np.argsort(a[:, 0], kind="stable")]
    return Series(a[:, 0], a[:, 1:], names)


def read_flight(path: str | Path, *, system: int | None = None) -> Flight:
    """Read a .tlog into a Flight of its vehicle (the autopilot of `system`, or the one
    rov_hil.link.log_sources picks); damage and gaps are reported in the Flight, not raised.
    A `system` the log does not hold is a one-line UserError."""
    reading = TlogReading()
    senders: dict[tuple[int, int], Sender] = {}
    rows: dict[tuple[int, int], _Rows] = {}
    for entry in read_tlog(path, reading):
        f = entry.frame
        key = (f.src_system, f.src_component)
        sender = senders.get(key)
        if sender is None:
            sender = senders[key] = Sender(*key)
            rows[key] = _Rows()
        sender.messages += 1
        rec = f.record
        if isinstance(rec, Attitude):
            sender.attitudes += 1
        elif isinstance(rec, Heartbeat) and sender.heartbeat is None:
            sender.heartbeat = rec
        rows[key].add(rec)
    pick = pick_vehicle(senders, system, str(path))
    mine = rows[pick.vehicle.key] if pick.vehicle is not None else _Rows()
    servo = _series(mine.srv, ("port", "starboard", "vertical"))
    attitude = _series(mine.att, ("roll", "pitch", "yaw", "p", "q", "r"))
    flight = Flight(
        source=str(path),
        attitude=attitude,
        imu=_series(mine.imu, ("ax", "ay", "az", "gx", "gy", "gz")),
        depth=_series(mine.dep, ("depth_m",)),
        position=_series(mine.pos, ("x", "y", "z", "vx", "vy", "vz")) if mine.pos else None,
        servo=servo,
        supply=_series(mine.sup, ("voltage_V",)),
        armed=_series(mine.arm, ("armed", "custom_mode")),
        status_texts=mine.texts,
        gcs_commands=sum(r.commands for key, r in rows.items() if pick.vehicle is None or key != pick.vehicle.key),
        reading=reading,
        clock_resets_s=mine.clock.resets,
        pick=pick,
        outputs=outputs_of(servo.t_s, mine.widths, mine.servo_functions),
    )
    if len(attitude) > 2:
        dt = np.diff(attitude.t_s)
        nominal = float(np.median(dt))
        for i in np.nonzero(dt > max(10 * nominal, 0.25))[0]:
            flight.gaps.append((float(attitude.t_s[i]), float(attitude.t_s[i + 1])))
    return flight


def relay_mismatch(flight: Flight, thrusters: int) -> str | None:
    """Why the log's vehicle cannot be a relay vehicle with `thrusters` relay-switched
    thrusters (a vehicle file's), in words; None when it can be (or says nothing either way:
    no SERVO_OUTPUT_RAW)."""
    out, v = flight.outputs, flight.vehicle
    if not out.samples or v is None:
        return None
    if flight.other_outputs:
        return f"the log is of {v.name} with {out.drive()}, not relays"
    if len(out.channels) > thrusters:
        return f"the log drives {len(out.channels)} relay outputs and the vehicle file has {thrusters} thrusters"
    return None


def levels_at(flight: Flight, t_s: np.ndarray) -> np.ndarray:
    """Relay levels (n, 3) in force at each time: zero-order hold of SERVO_OUTPUT_RAW."""
    if len(flight.servo) == 0:
        return np.zeros((len(t_s), 3))
    idx = np.searchsorted(flight.servo.t_s, t_s, side="right") - 1
    out = flight.servo.values[np.clip(idx, 0, None)].copy()
    out[idx < 0] = 0.0
    return out


def supply_at(flight: Flight, t_s: np.ndarray, default_V: float) -> np.ndarray:
    """Thruster supply voltage at each time (held from SYS_STATUS; the default before any)."""
    if len(flight.supply) == 0:
        return np.full(len(t_s), default_V)
    idx = np.searchsorted(flight.supply.t_s, t_s, side="right") - 1
    out = flight.supply.values[np.clip(idx, 0, None), 0].copy()
    out[idx < 0] = flight.supply.values[0, 0]
    return out


__all__ = ["G_DEPTH_M_S2", "Flight", "Series", "levels_at", "read_flight", "relay_mismatch", "supply_at"]


def _interp(series: Series, t_s: float) -> np.ndarray:
    return np.array([np.interp(t_s, series.t_s, series.values[:, k]) for k in range(series.values.shape[1])])


def measured_state_at(flight: Flight, t_s: float) -> list[float]:
    """Model state (13) at t_s from the measurements: pose, and body velocity from NED velocity.

    Without external positioning the horizontal position starts at the origin and the
    velocity at zero: the caller should then compare only what was measured.
    """
    from rov_hil.core.attitude import quaternion_from_euler

    roll, pitch, yaw, p, q, r = (float(v) for v in _interp(flight.attitude, t_s))
    if flight.position is not None and len(flight.position):
        x, y, z, vn, ve, vd = (float(v) for v in _interp(flight.position, t_s))
    else:
        x = y = vn = ve = vd = 0.0
        z = float(_interp(flight.depth, t_s)[0]) if len(flight.depth) else 0.0
    if len(flight.depth):
        z = float(_interp(flight.depth, t_s)[0])  # the pressure sensor is the better depth
    qw, qx, qy, qz = quaternion_from_euler(roll, pitch, yaw)
    # Body velocity = R^T v_ned.
    r00 = 1 - 2 * (qy * qy + qz * qz)
    r01 = 2 * (qx * qy - qw * qz)
    r02 = 2 * (qx * qz + qw * qy)
    r10 = 2 * (qx * qy + qw * qz)
    r11 = 1 - 2 * (qx * qx + qz * qz)
    r12 = 2 * (qy * qz - qw * qx)
    r20 = 2 * (qx * qz - qw * qy)
    r21 = 2 * (qy * qz + qw * qx)
    r22 = 1 - 2 * (qx * qx + qy * qy)
    u = r00 * vn + r10 * ve + r20 * vd
    v = r01 * vn + r11 * ve + r21 * vd
    w = r02 * vn + r12 * ve + r22 * vd
    return [x, y, z, qw, qx, qy, qz, u, v, w, p, q, r]


def flight_wear(flight: Flight, budget=None):
    """Relay operations per physical relay over a recorded flight, from its SERVO_OUTPUT_RAW
    (sent at every relay change, so no change is missed): a rov_hil.core.wear.WearReport."""
    from rov_hil.core.wear import wear_from_levels

    levels = flight.servo.values.astype(int) if len(flight.servo) else np.zeros((0, 3), dtype=int)
    return wear_from_levels(flight.servo.t_s, levels, budget)
