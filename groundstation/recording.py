"""The 3D flight recording: the ONE module of the project that makes Rerun calls.

A Recorder consumes telemetry records (or Frames) and logs them on an injected
rr.RecordingStream:

- timeline "vehicle_time": the vehicle's own clock (time_boot_ms / time_usec), made
  monotonic across reboots and the 32-bit wrap of SERVO_OUTPUT_RAW.time_usec;
- static scene, logged once: world axes NED (RIGHT_HAND_Z_DOWN), the body axes FRD, the
  vehicle's box at its real dimensions, the series styles, a default blueprint;
- world/vehicle: a complete Transform3D (translation and quaternion) for every ATTITUDE:
  north/east from the latest LOCAL_POSITION_NED, down from the latest SCALED_PRESSURE2
  depth (the better depth sensor), else LOCAL_POSITION_NED's z; without any positioning
  the vehicle stays at north = east = 0;
- world/vehicle/thrusters: one arrow per thruster, along its direction, as long as its
  nominal force (relay level x supply voltage through the vehicle file's thrust constants);
- world/trajectory/NNNN: the track, in 30 s segments (each segment re-sent while it grows
  with a live viewer, sent once when it closes to a file);
- plots/...: depth, heading, roll/pitch, relay states, supply, the pilot's demand; log: text.

Frames are queued, then folded in and sent as columns (send_columns) every 2 s (five
times a second with a live viewer): much cheaper than one log call per message. With
threaded=True (what a run uses) the folding happens on the recorder's own thread, so the
link loop only appends to a list: at 20x a fold of 2 s of frames takes tens of ms, which
on the link thread was a stall the pilot failsafe could see. A live viewer lags <= 0.2 s.
The recorder reads the vehicle FILE for static geometry only; it never runs the model.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import rerun.sinks  # noqa: F401  (rr.sinks.spawn)

from groundstation.vehicle_clock import VehicleClock
from hil.rerun_cli import disable_analytics, rerun_cli
from hil.telemetry import (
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

APPLICATION_ID = "rov-hil"
TIMELINE = "vehicle_time"
FLUSH_EVERY_S = 2.0  # wall time, to a file
LIVE_FLUSH_EVERY_S = 0.2  # with a live viewer
# Each entity path costs the SDK a few kB for the life of the stream, so the track is cut
# into few, long segments (120 an hour), not one per few seconds.
SEGMENT_S = 30.0
ARROW_M_PER_N = 0.05  # a 3.7 N thruster draws a 0.19 m arrow

POSE = "world/vehicle"
HULL = "world/vehicle/hull"
THRUSTERS = "world/vehicle/thrusters"
TRAJECTORY = "world/trajectory"
SERIES = {
    # entity -> (series names, colours); one row per message, one scalar per series
    "plots/depth": (["depth [m]"], [(30, 144, 255)]),
    "plots/heading": (["heading [deg]"], [(255, 165, 0)]),
    "plots/attitude": (["roll [deg]", "pitch [deg]"], [(220, 20, 60), (50, 205, 50)]),
    "plots/relays": (["port", "starboard", "vertical"], [(220, 20, 60), (50, 205, 50), (30, 144, 255)]),
    "plots/supply": (["supply [V]"], [(200, 200, 0)]),
    "plots/pilot": (["forward", "up", "yaw"], [(220, 20, 60), (30, 144, 255), (255, 165, 0)]),
}
THRUSTER_COLOURS = [(220, 20, 60), (50, 205, 50), (30, 144, 255)]


def quaternion_xyzw(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Body-to-NED rotation of ZYX Euler angles, as (x, y, z, w)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def quaternion_xyzw_array(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """quaternion_xyzw for arrays: (n, 4)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.column_stack([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])


# -- the blueprint and the stream ---------------------------------------------------------


def default_blueprint() -> rrb.Blueprint:
    """3D view of the vehicle in NED on the left; time series and the log on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="vehicle (NED)", origin="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="depth", origin="plots/depth"),
                rrb.TimeSeriesView(name="heading", origin="plots/heading"),
                rrb.TimeSeriesView(name="roll and pitch", origin="plots/attitude"),
                rrb.TimeSeriesView(name="relays", origin="plots/relays"),
                rrb.TimeSeriesView(name="pilot demand", origin="plots/pilot"),
                rrb.TextLogView(name="messages", origin="log"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def open_stream(rrd_path: str | Path | None = None, *, spawn: bool = False,
                recording_name: str | None = None) -> rr.RecordingStream:
    """A RecordingStream saving to rrd_path and/or streaming to a spawned viewer."""
    disable_analytics()
    # Our rows arrive already batched (send_columns): the batcher need not wake often.
    tick = LIVE_FLUSH_EVERY_S if spawn else FLUSH_EVERY_S
    rec = rr.RecordingStream(APPLICATION_ID, batcher_config=rr.ChunkBatcherConfig(flush_tick=tick))
    if recording_name:
        rec.send_recording_name(recording_name)
    bp = default_blueprint()
    sinks = []
    if spawn:
        # the viewer bundled beside this Python (the venv's bin need not be on PATH)
        try:
            rr.sinks.spawn(connect=False, executable_path=rerun_cli(), hide_welcome_screen=True, recording=rec)
            sinks.append(rr.GrpcSink())
        except (RuntimeError, OSError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            print(f"hil: could not start the Rerun viewer ({first}); recording to the file only", file=sys.stderr)
    if rrd_path is not None:
        Path(rrd_path).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(rrd_path)))
    if sinks:
        rec.set_sinks(*sinks, default_blueprint=bp)
    return rec


def rrd_path_for(tlog_path: str | Path) -> Path:
    """Where a run's .rrd goes by default: beside its .tlog, same stem."""
    return Path(tlog_path).with_suffix(".rrd")


# -- the recorder -------------------------------------------------------------------------


class Recorder:
    """Logs telemetry on `rec`. Call on_frames for what the link received, note_sent for
    what the ground station sent, close() at the end.

    flush_every_s: how much wall time to queue frames before folding them in and sending
    columns (small for a live viewer, larger for a file: each send has a fixed cost).
    threaded: fold and send on a thread of the recorder's own (callers only queue).
    """

    def __init__(self, rec: rr.RecordingStream, *, vehicle=None, vehicle_system: int = VEHICLE_SYSTEM,
                 flush_every_s: float = FLUSH_EVERY_S, threaded: bool = False) -> None:
        self.rec = rec
        self.vehicle = vehicle if vehicle is not None else _default_vehicle()
        self.vehicle_system = vehicle_system
        self.flush_every_s = flush_every_s
        # re-log the growing track segment at every flush (a live viewer), else when it closes
        self.live_segments = flush_every_s < FLUSH_EVERY_S
        self.clock = VehicleClock()
        self.pose_rows = 0
        self.path: Path | None = None  # the .rrd, when open_recorder made one
        self.errors: list[str] = []  # what went wrong while closing (a live viewer gone, say)
        # buffered rows, sent as columns by flush()
        self._att_t: list[float] = []
        self._att: list[tuple] = []  # (north, east, down, roll, pitch, yaw)
        self._dep_t: list[float] = []
        self._dep: list[float] = []
        self._srv_t: list[float] = []
        self._srv: list[tuple] = []
        self._sup_t: list[float] = []
        self._sup: list[float] = []
        self._pil_t: list[float] = []
        self._pil: list[tuple] = []
        self._arw_t: list[float] = []
        self._arw: list[tuple] = []  # (origins, vectors, labels) of one thruster-arrow update
        self._txt_t: list[float] = []
        self._txt: list[tuple[str, str]] = []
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
        rec.log(HULL, rr.Boxes3D(half_sizes=[[v.length_m / 2, v.overall_width_m / 2, v.height_with_floats_m / 2]],
                                 colors=[(255, 200, 0)], fill_mode="MajorWireframe", labels=[v.name]),
                static=True)
        for entity, (labels, colours) in SERIES.items():
            rec.log(entity, rr.SeriesLines(names=labels, colors=colours), static=True)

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
        vs, vc = self.vehicle_system, VEHICLE_COMPONENT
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
                self._pil_t.append(t)
                self._pil.append((r.x, r.z, r.r))

    def _on_attitude(self, r: Attitude) -> None:
        t = self.clock.ms(r.time_boot_ms)
        self._att_t.append(t)
        self._att.append((*self._xyz, r.roll_rad, r.pitch_rad, r.yaw_rad))
        self.pose_rows += 1

    def _on_pressure(self, r: ScaledPressure2) -> None:
        t = self.clock.ms(r.time_boot_ms)
        self._depth = d = r.depth_m
        self._dep_t.append(t)
        self._dep.append(d)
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
        us = r.servo_us[:3]
        self._srv_t.append(t)
        self._srv.append(us)  # pulse widths; relay levels are taken at flush, vectorised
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
            self._sup_t.append(t)
            self._sup.append(r.voltage_V)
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
        self._arw_t.append(t)
        self._arw.append((origins, vectors, labels))

    def thrust_N(self, volts: float) -> float:
        """The vehicle file's nominal thrust law: k * sign(V) * max(|V| - deadband, 0)."""
        v = self.vehicle
        mag = v.k_N_per_V * max(abs(volts) - v.deadband_V, 0.0)
        return mag if volts >= 0 else -mag * v.reverse_ratio

    def _text(self, text: str, level: str) -> None:
        t = self.clock.now_s
        self._txt_t.append(t if t is not None else 0.0)  # before any vehicle time: at its start
        self._txt.append((text, level))

    # -- sending columns ------------------------------------------------------------------

    def _send(self, entity: str, t: list[float], columns) -> None:
        self.rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t))], columns=columns)

    def flush(self) -> None:
        """Send the buffered rows as columns."""
        if self._att_t:
            a = np.asarray(self._att, dtype=np.float64)
            roll, pitch, yaw = a[:, 3], a[:, 4], a[:, 5]
            self._send(POSE, self._att_t, rr.Transform3D.columns(
                translation=a[:, 0:3], quaternion=quaternion_xyzw_array(roll, pitch, yaw)))
            self._send("plots/heading", self._att_t, rr.Scalars.columns(scalars=np.degrees(yaw) % 360.0))
            self._send("plots/attitude", self._att_t, rr.Scalars.columns(scalars=np.degrees(a[:, 3:5])))
            self._att_t, self._att = [], []
        if self._dep_t:
            self._send("plots/depth", self._dep_t, rr.Scalars.columns(scalars=np.asarray(self._dep)))
            self._dep_t, self._dep = [], []
        if self._srv_t:
            us = np.asarray(self._srv, dtype=np.float64)
            frac = (us - 1500.0) / 400.0  # the nearest relay level, as servo_us_to_level
            levels = np.where(frac > 0.5, 1.0, np.where(frac < -0.5, -1.0, 0.0))
            self._send("plots/relays", self._srv_t, rr.Scalars.columns(scalars=levels))
            self._srv_t, self._srv = [], []
        if self._sup_t:
            self._send("plots/supply", self._sup_t, rr.Scalars.columns(scalars=np.asarray(self._sup)))
            self._sup_t, self._sup = [], []
        if self._pil_t:
            p = np.asarray(self._pil, dtype=np.float64)
            p = np.column_stack([p[:, 0] / 1000.0, (p[:, 1] - 500.0) / 500.0, p[:, 2] / 1000.0])
            self._send("plots/pilot", self._pil_t, rr.Scalars.columns(scalars=p))
            self._pil_t, self._pil = [], []
        if self._arw_t:
            # Sent as columns like the rest: one log call per update made the SDK's memory grow.
            n = len(self._arw_t)
            arrows = len(self._arw[0][0])
            self._send(THRUSTERS, self._arw_t, rr.Arrows3D.columns(
                origins=[o for row in self._arw for o in row[0]], vectors=[v for row in self._arw for v in row[1]],
                labels=[lb for row in self._arw for lb in row[2]],
                colors=THRUSTER_COLOURS[:arrows] * n, radii=[0.006] * (arrows * n)).partition([arrows] * n))
            self._arw_t, self._arw = [], []
        if self._txt_t:
            self._send("log", self._txt_t, rr.TextLog.columns(text=[x[0] for x in self._txt],
                                                              level=[x[1] for x in self._txt]))
            self._txt_t, self._txt = [], []
        if self._segment_dirty and self.live_segments:
            self._send_segment(self._segment_t)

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

    def __enter__(self) -> "Recorder":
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


def _default_vehicle():
    from hil.model.vehicle import load_vehicle  # static geometry only: the model is never run

    return load_vehicle(None)


def open_recorder(rrd_path: str | Path | None, *, spawn: bool = False, vehicle=None,
                  vehicle_path: str | Path | None = None) -> Recorder | None:
    """The recorder a run uses: None when neither a file nor a viewer is wanted."""
    if rrd_path is None and not spawn:
        return None
    if vehicle is None and vehicle_path is not None:
        from hil.model.vehicle import load_vehicle

        vehicle = load_vehicle(vehicle_path)
    name = Path(rrd_path).stem if rrd_path is not None else None
    recorder = Recorder(open_stream(rrd_path, spawn=spawn, recording_name=name), vehicle=vehicle,
                        flush_every_s=LIVE_FLUSH_EVERY_S if spawn else FLUSH_EVERY_S, threaded=True)
    recorder.path = Path(rrd_path) if rrd_path is not None else None
    return recorder


def add_recording_arguments(parser) -> None:
    """The recording options of a command that flies (`hil run`)."""
    parser.add_argument("--rerun-spawn", action="store_true",
                        help="open the Rerun viewer and stream the flight to it live")
    parser.add_argument("--no-rrd", action="store_true", help="do not write a .rrd beside the .tlog")


def recorder_for_run(args, tlog_path: str | Path | None, *, vehicle=None) -> Recorder | None:
    """A run's recorder from its arguments: the .rrd beside the .tlog unless --no-rrd."""
    rrd = None if getattr(args, "no_rrd", False) or tlog_path is None else rrd_path_for(tlog_path)
    return open_recorder(rrd, spawn=getattr(args, "rerun_spawn", False), vehicle=vehicle,
                         vehicle_path=getattr(args, "vehicle", None) if vehicle is None else None)


__all__ = ["Recorder", "VehicleClock", "open_stream", "open_recorder", "recorder_for_run",
           "add_recording_arguments", "rrd_path_for", "disable_analytics", "rerun_cli", "quaternion_xyzw",
           "default_blueprint"]
