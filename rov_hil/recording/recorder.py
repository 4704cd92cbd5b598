"""The Recorder: telemetry records in, Rerun columns out (see the package's docstring)."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from rov_hil.core.attitude import quaternion_xyzw
from rov_hil.core.servo import servo_us_to_level_array
from rov_hil.core.thrust import thrust_N
from rov_hil.core.vehicle_clock import VehicleClock
from rov_hil.recording.scene import (
    ARROW_M_PER_N,
    FLUSH_EVERY_S,
    HULL,
    OUTPUTS,
    POSE,
    RELAYS,
    SEGMENT_S,
    SERIES,
    THRUSTER_COLOURS,
    THRUSTERS,
    TIMELINE,
    TRAJECTORY,
)
from rov_hil.telemetry import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    MAV_TYPE_GCS,
    VEHICLE_COMPONENT,
    VEHICLE_SYSTEM,
    Attitude,
    Frame,
    Heartbeat,
    LocalPositionNed,
    ManualControl,
    Record,
    ScaledPressure2,
    ServoOutputRaw,
    StatusText,
    SysStatus,
)


class Rows:
    """One buffer of timestamped rows for one kind of data, emptied at every flush."""

    __slots__ = ("rows", "t")

    def __init__(self) -> None:
        self.t: list[float] = []
        self.rows: list = []

    def add(self, t: float, row) -> None:
        self.t.append(t)
        self.rows.append(row)

    def take(self) -> tuple[list[float], list]:
        t, rows = self.t, self.rows
        self.t, self.rows = [], []
        return t, rows


def _default_vehicle():
    from rov_hil.model.vehicle import load_vehicle  # static geometry only: the model is never run

    return load_vehicle(None)


@dataclass(frozen=True)
class OtherVehicle:
    """A log's vehicle that is not ROV-LINK.md's relay vehicle (an ArduSub ROV, say): what to
    call it, and the SERVO_OUTPUT_RAW channels it drives, recorded as pulse widths. Nothing
    of the vehicle file is drawn for it (no hull of that shape, no relays, no thrust arrows)."""

    label: str
    channels: tuple[int, ...]


OTHER_HULL_HALF_M = (0.25, 0.2, 0.12)  # a marker box for a vehicle whose shape the log does not give


class Recorder:
    """Logs telemetry on `rec`. Call on_frames for what the link received, note_sent for
    what the ground station sent, close() at the end.

    flush_every_s: how much wall time to queue frames before folding them in and sending
    columns (small for a live viewer, larger for a file: each send has a fixed cost).
    threaded: fold and send on a thread of the recorder's own (callers only queue).
    """

    def __init__(self, rec: rr.RecordingStream, *, vehicle=None, vehicle_system: int = VEHICLE_SYSTEM,
                 vehicle_component: int = VEHICLE_COMPONENT, other: OtherVehicle | None = None,
                 flush_every_s: float = FLUSH_EVERY_S, threaded: bool = False) -> None:
        self.rec = rec
        self.vehicle = vehicle if vehicle is not None else _default_vehicle()
        self.vehicle_system = vehicle_system
        self.vehicle_component = vehicle_component
        self.other = other
        self.flush_every_s = flush_every_s
        # re-log the growing track segment at every flush (a live viewer), else when it closes
        self.live_segments = flush_every_s < FLUSH_EVERY_S
        self.clock = VehicleClock()
        self.pose_rows = 0
        self.path: Path | None = None  # the .rrd, when open_recorder made one
        self.errors: list[str] = []  # what went wrong while closing (a live viewer gone, say)
        # buffered rows, sent as columns by flush(): one Rows per kind, one sender per Rows
        self._rows = {kind: Rows() for kind in self._senders()}
        self._xyz = (0.0, 0.0, 0.0)  # translation of the next pose
        self._north_east: tuple[float, float] | None = None
        self._down_pos: float | None = None
        self._depth: float | None = None
        self._supply_V = float(self.vehicle.supply_V)
        self._levels: tuple[int, ...] | None = None
        self._servo_us: tuple[int, ...] | None = None
        self._arrow_key: tuple | None = None
        self._segment_index = 0
        self._segment: list[tuple[float, float, float]] = []
        self._segment_dirty = False
        self._segment_start_s: float | None = None
        self._segment_t = 0.0
        self._pending: list[Frame] = []
        self._pending_lock = threading.Lock()  # the queue is shared with the caller's thread
        self._fold_lock = threading.Lock()  # one fold at a time (the thread, or close())
        self._batch_frames = 4096
        self._next_drain = time.monotonic() + flush_every_s
        self.folds = 0
        self.fold_s_max = 0.0  # longest fold + send, wall seconds
        self.last_fold_frames = 0  # how deep the queue was when last emptied
        self.fold_cpu_s = 0.0  # CPU of folding and sending (on whichever thread did it)
        self._last_hb: Heartbeat | None = None
        self._closed = False
        self._dispatch = {
            Attitude: self._on_attitude,
            ScaledPressure2: self._on_pressure,
            LocalPositionNed: self._on_position,
            ServoOutputRaw: self._on_servo,
            SysStatus: self._on_sys_status,
            StatusText: self._on_text,
            Heartbeat: self._on_heartbeat,
        }
        self._log_static()
        self._stop = threading.Event()
        self._stopped = False
        self._thread: threading.Thread | None = None
        if threaded:
            self._thread = threading.Thread(target=self._run, name="rerun-recorder", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.flush_every_s):
            try:
                self.drain()
            except Exception as exc:  # never take the link down with the recording; say why once
                self.errors.append(f"recording stopped: {type(exc).__name__}: {exc}")
                self._stopped = True  # callers stop queueing: the queue would only grow
                with self._pending_lock:
                    self._pending = []
                return

    @property
    def pending(self) -> int:
        """Frames queued and not yet folded in."""
        return len(self._pending)

    # -- static scene ---------------------------------------------------------------------

    def _log_static(self) -> None:
        rec, v = self.rec, self.vehicle
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)  # x north, y east, z down
        rec.log(POSE, rr.ViewCoordinates.FRD, static=True)  # body: x forward, y starboard, z down
        if self.other is None:
            half, label = [v.length_m / 2, v.overall_width_m / 2, v.height_with_floats_m / 2], v.name
        else:
            half, label = list(OTHER_HULL_HALF_M), f"{self.other.label} (its shape is not in the log)"
        rec.log(HULL, rr.Boxes3D(half_sizes=[half], colors=[(255, 200, 0)], fill_mode="MajorWireframe",
                                 labels=[label]), static=True)
        for entity, (labels, colours) in SERIES.items():
            if entity == RELAYS and self.other is not None:
                continue
            rec.log(entity, rr.SeriesLines(names=labels, colors=colours), static=True)
        if self.other is not None:
            rec.log(OUTPUTS, rr.SeriesLines(names=[f"servo{c} [us]" for c in self.other.channels]), static=True)

    # -- input ----------------------------------------------------------------------------

    def on_frames(self, frames) -> None:
        """Frames from the link. They are only queued here (the link loop pays next to
        nothing); every flush_every_s of wall time they are folded in and sent as columns."""
        if self._stopped:  # the recording failed (see errors): keep nothing
            return
        with self._pending_lock:
            self._pending.extend(frames)
            n = len(self._pending)
        if self._thread is None and (n >= self._batch_frames or time.monotonic() >= self._next_drain):
            self.drain()

    def note_sent(self, r: Record) -> None:
        """Something the ground station sent (queued in order with the vehicle's frames)."""
        if self._stopped:
            return
        with self._pending_lock:
            self._pending.append(Frame(r, GCS_SYSTEM, GCS_COMPONENT, 0, b""))

    def drain(self) -> None:
        """Fold every queued frame into rows and send them."""
        with self._fold_lock:
            t0, c0 = time.perf_counter(), time.thread_time()
            self._fold()
            self.folds += 1
            self.fold_s_max = max(self.fold_s_max, time.perf_counter() - t0)
            self.fold_cpu_s += time.thread_time() - c0

    def _fold(self) -> None:
        with self._pending_lock:
            pending, self._pending = self._pending, []
        self.last_fold_frames = len(pending)
        vs, vc = self.vehicle_system, self.vehicle_component
        dispatch = self._dispatch
        for f in pending:
            if f.src_system == vs and f.src_component == vc:
                handler = dispatch.get(type(f.record))
                if handler is not None:
                    handler(f.record)
            elif f.src_system == GCS_SYSTEM:
                self.on_sent(f.record)
        self.flush()
        self._next_drain = time.monotonic() + self.flush_every_s

    def on_sent(self, r: Record) -> None:
        """One record the ground station sent (the pilot's demand goes to plots/pilot)."""
        if isinstance(r, ManualControl):
            t = self.clock.now_s
            if t is not None:
                self._rows["pil"].add(t, (r.x, r.z, r.r))

    def _on_attitude(self, r: Attitude) -> None:
        t = self.clock.ms(r.time_boot_ms)
        self._rows["att"].add(t, (*self._xyz, r.roll_rad, r.pitch_rad, r.yaw_rad))
        self.pose_rows += 1

    def _on_pressure(self, r: ScaledPressure2) -> None:
        t = self.clock.ms(r.time_boot_ms)
        self._depth = d = r.depth_m
        self._rows["dep"].add(t, d)
        self._set_xyz()

    def _on_position(self, r: LocalPositionNed) -> None:
        t = self.clock.ms(r.time_boot_ms)
        self._north_east = (r.x_m, r.y_m)
        self._down_pos = r.z_m
        self._set_xyz()
        self._track(t, self._xyz)

    def _set_xyz(self) -> None:
        ne = self._north_east or (0.0, 0.0)
        down = self._depth if self._depth is not None else (self._down_pos or 0.0)
        self._xyz = (ne[0], ne[1], down)

    def _on_servo(self, r: ServoOutputRaw) -> None:
        t = self.clock.usec32(r.time_usec)
        if self.other is not None:
            self._rows["out"].add(t, [r.servo_us[c - 1] if c <= len(r.servo_us) else 0 for c in self.other.channels])
            return
        us = r.servo_us[:3]
        self._rows["srv"].add(t, us)  # pulse widths; relay levels are taken at flush, vectorised
        if us != self._servo_us:
            self._servo_us = us
            levels = r.levels
            if levels != self._levels:
                self._levels = levels
                self._arrows(t)

    def _on_sys_status(self, r: SysStatus) -> None:
        t = self.clock.now_s
        if t is not None:
            self._supply_V = r.voltage_V
            self._rows["sup"].add(t, r.voltage_V)
            self._arrows(t)

    def _on_text(self, r: StatusText) -> None:
        self._text(r.text, _level(r.severity))

    def _on_heartbeat(self, r: Heartbeat) -> None:
        if r.type == MAV_TYPE_GCS:
            return
        prev = self._last_hb
        if prev is None or prev.armed != r.armed or prev.custom_mode != r.custom_mode:
            self._text(f"{'ARMED' if r.armed else 'disarmed'}, mode {r.mode_name}", "INFO")
        self._last_hb = r

    # -- rows logged at once (rare) -------------------------------------------------------

    def _track(self, t: float, p: tuple[float, float, float]) -> None:
        if self._segment_start_s is None:
            self._segment_start_s = t
        elif t - self._segment_start_s >= SEGMENT_S and len(self._segment) >= 2:
            self._send_segment(t)  # close this segment; the next one starts at its last point
            self._segment_index += 1
            self._segment = [self._segment[-1]]
            self._segment_start_s = t
        if not self._segment or math.dist(self._segment[-1], p) >= 0.005:
            self._segment.append(p)
            self._segment_dirty = True
        self._segment_t = t

    def _send_segment(self, t: float) -> None:
        if len(self._segment) >= 2 and self._segment_dirty:
            self._send(f"{TRAJECTORY}/{self._segment_index:04d}", [t],
                       rr.LineStrips3D.columns(strips=[self._segment], colors=[(0, 200, 255)], radii=[0.005]))
            self._segment_dirty = False

    def _arrows(self, t: float) -> None:
        if self._levels is None:
            return
        key = (self._levels, round(self._supply_V, 1))
        if key == self._arrow_key:
            return
        self._arrow_key = key
        v = self.vehicle
        origins, vectors, labels = [], [], []
        for th, lv in zip(v.thrusters, self._levels):
            force = self.thrust_N(lv * self._supply_V)
            origins.append(th.position_m)
            vectors.append(tuple(d * force * ARROW_M_PER_N for d in th.direction))
            labels.append(f"{th.name} {force:+.1f} N")
        self._rows["arw"].add(t, (origins, vectors, labels))

    def thrust_N(self, volts: float) -> float:
        """The vehicle file's nominal thrust law (rov_hil.core.thrust)."""
        v = self.vehicle
        return thrust_N(volts, v.k_N_per_V, v.deadband_V, v.reverse_ratio)

    def _text(self, text: str, level: str) -> None:
        t = self.clock.now_s
        self._rows["txt"].add(t if t is not None else 0.0, (text, level))  # before any vehicle time: at its start

    # -- sending columns ------------------------------------------------------------------

    def _send(self, entity: str, t: list[float], columns) -> None:
        self.rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t))], columns=columns)

    def _senders(self):
        """kind -> function sending that kind's rows (times, rows) as columns."""
        return {"att": self._send_poses, "dep": self._send_depth, "srv": self._send_relays,
                "out": self._send_outputs, "sup": self._send_supply, "pil": self._send_pilot,
                "arw": self._send_arrows, "txt": self._send_text}

    def flush(self) -> None:
        """Send the buffered rows as columns."""
        for kind, send in self._senders().items():
            rows = self._rows[kind]
            if rows.t:
                send(*rows.take())
        if self._segment_dirty and self.live_segments:
            self._send_segment(self._segment_t)

    def _send_poses(self, t: list[float], rows: list) -> None:
        a = np.asarray(rows, dtype=np.float64)
        roll, pitch, yaw = a[:, 3], a[:, 4], a[:, 5]
        self._send(POSE, t, rr.Transform3D.columns(translation=a[:, 0:3], quaternion=quaternion_xyzw(roll, pitch, yaw)))
        self._send("plots/heading", t, rr.Scalars.columns(scalars=np.degrees(yaw) % 360.0))
        self._send("plots/attitude", t, rr.Scalars.columns(scalars=np.degrees(a[:, 3:5])))

    def _send_depth(self, t: list[float], rows: list) -> None:
        self._send("plots/depth", t, rr.Scalars.columns(scalars=np.asarray(rows)))

    def _send_relays(self, t: list[float], rows: list) -> None:
        self._send(RELAYS, t, rr.Scalars.columns(scalars=servo_us_to_level_array(rows)))

    def _send_outputs(self, t: list[float], rows: list) -> None:
        self._send(OUTPUTS, t, rr.Scalars.columns(scalars=np.asarray(rows, dtype=np.float64)))

    def _send_supply(self, t: list[float], rows: list) -> None:
        self._send("plots/supply", t, rr.Scalars.columns(scalars=np.asarray(rows)))

    def _send_pilot(self, t: list[float], rows: list) -> None:
        p = np.asarray(rows, dtype=np.float64)
        p = np.column_stack([p[:, 0] / 1000.0, (p[:, 1] - 500.0) / 500.0, p[:, 2] / 1000.0])
        self._send("plots/pilot", t, rr.Scalars.columns(scalars=p))

    def _send_arrows(self, t: list[float], rows: list) -> None:
        # Sent as columns like the rest: one log call per update made the SDK's memory grow.
        n = len(t)
        arrows = len(rows[0][0])
        self._send(THRUSTERS, t, rr.Arrows3D.columns(
            origins=[o for row in rows for o in row[0]], vectors=[v for row in rows for v in row[1]],
            labels=[lb for row in rows for lb in row[2]],
            colors=THRUSTER_COLOURS[:arrows] * n, radii=[0.006] * (arrows * n)).partition([arrows] * n))

    def _send_text(self, t: list[float], rows: list) -> None:
        self._send("log", t, rr.TextLog.columns(text=[x[0] for x in rows], level=[x[1] for x in rows]))

    def close(self) -> None:
        """Flush everything and let the stream write it out."""
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
        self.drain()
        self._send_segment(self._segment_t)
        try:
            self.rec.flush(timeout_sec=10.0)
        except RuntimeError as exc:  # a live viewer that went away: the file sink is unaffected
            self.errors.append(str(exc).splitlines()[0])
        if self.path is not None:
            self.rec.disconnect()  # close the file sink: the .rrd is complete on disk

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()



def _level(severity: int) -> str:
    if severity <= 3:
        return "ERROR"
    if severity == 4:
        return "WARN"
    if severity <= 6:
        return "INFO"
    return "DEBUG"

