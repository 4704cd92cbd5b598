"""Recorded flights: a .tlog turned into a .rrd, or played back through the console.

tlog_to_rrd() feeds every frame of a .tlog to the Recorder, so a replayed .rrd and the
one recorded live carry the same entities. ReplayLink is a Link (rov_hil.link.records) over a
.tlog that releases the frames at the pace they were recorded (wall-clock record stamps,
scaled by `speed`): the console shows a replay exactly as it showed the flight. It is
read-only: nothing is ever sent.
"""

from __future__ import annotations

import time
from collections import deque
from pathlib import Path

from rov_hil.files import StagedFile
from rov_hil.link.records import LinkHealth
from rov_hil.link.tlog import TlogReading, read_tlog
from rov_hil.recording import OtherVehicle, open_recorder, rrd_path_for
from rov_hil.telemetry import MAV_TYPE_GCS, VEHICLE_COMPONENT, VEHICLE_SYSTEM, Frame, Heartbeat, Record


def tlog_to_rrd(tlog: str | Path, rrd: str | Path | None = None, *, vehicle=None, spawn: bool = False,
                reading: TlogReading | None = None, source: tuple[int, int] | None = None,
                other: OtherVehicle | None = None) -> tuple[Path | None, int, int]:
    """Write the .rrd of a recorded flight; returns (rrd path, frames read, pose rows).
    source: the vehicle's (system, component) when not 1/1; other: a vehicle that is not
    ROV-LINK.md's relay vehicle (rov_hil.recording.OtherVehicle). The recording appears whole
    when it is done, or not at all (rov_hil.files.StagedFile)."""
    rrd_path = Path(rrd) if rrd is not None else rrd_path_for(tlog)
    frames = 0
    batch: list[Frame] = []
    with StagedFile(rrd_path) as tmp:
        recorder = open_recorder(tmp, spawn=spawn, vehicle=vehicle, name=rrd_path.stem, source=source, other=other)
        try:
            for entry in read_tlog(tlog, reading):
                batch.append(entry.frame)
                frames += 1
                if len(batch) >= 512:
                    recorder.on_frames(batch)
                    batch = []
            recorder.on_frames(batch)
        finally:
            recorder.close()
    return rrd_path, frames, recorder.pose_rows



class ReplayLink:
    """A .tlog as a read-only Link, paced by its records' wall-clock stamps."""

    def __init__(self, tlog: str | Path, *, speed: float = 1.0, clock=time.monotonic, loop: bool = False,
                 source: tuple[int, int] | None = None) -> None:
        if speed <= 0:
            raise ValueError("speed must be positive")
        source = source or (VEHICLE_SYSTEM, VEHICLE_COMPONENT)  # the vehicle's (system, component)
        self.path = Path(tlog)
        self.reading = TlogReading()
        self._entries = [e for e in read_tlog(self.path, self.reading)
                         if (e.frame.src_system, e.frame.src_component) == source]
        self.speed = speed
        self.loop = loop
        self._clock = clock
        self._t0_wall = self._entries[0].t_wall_usec if self._entries else 0
        self._start: float | None = None
        self._i = 0
        self._closed = False
        self._received = 0
        self._lost = 0
        self._last_seq: int | None = None
        self._rx_bytes = 0
        self._last_hb_replay_s: float | None = None
        self._recent: deque[tuple[float, str]] = deque()

    def frames(self) -> list[Frame]:
        """Every vehicle frame of the log, in order."""
        return [e.frame for e in self._entries]

    @property
    def finished(self) -> bool:
        return self._i >= len(self._entries)

    def _replay_s(self) -> float:
        now = self._clock()
        if self._start is None:
            self._start = now
        return (now - self._start) * self.speed

    def poll(self, timeout_s: float = 0.05) -> list[Frame]:
        if self._closed:
            raise ValueError("replay link closed")
        t = self._replay_s()
        out: list[Frame] = []
        entries = self._entries
        while self._i < len(entries) and (entries[self._i].t_wall_usec - self._t0_wall) / 1e6 <= t:
            out.append(entries[self._i].frame)
            self._i += 1
        if not out:
            if self._i < len(entries):
                due = (entries[self._i].t_wall_usec - self._t0_wall) / 1e6
                time.sleep(max(0.0, min(timeout_s, (due - t) / self.speed)))
            else:
                if self.loop and entries:
                    self._i = 0
                    self._start = self._clock()
                time.sleep(timeout_s)
            return out
        for f in out:
            self._received += 1
            self._rx_bytes += len(f.raw)
            if self._last_seq is not None:
                gap = (f.seq - self._last_seq - 1) & 0xFF
                if gap < 128:  # a larger "gap" is a restart or a reordering, not loss
                    self._lost += gap
            self._last_seq = f.seq
            name = type(f.record).__name__
            self._recent.append((t, name))
            if isinstance(f.record, Heartbeat) and f.record.type != MAV_TYPE_GCS:
                self._last_hb_replay_s = t
        while self._recent and t - self._recent[0][0] > 1.0:
            self._recent.popleft()
        return out

    def send(self, record: Record) -> None:
        """A replay sends nothing."""

    def health(self) -> LinkHealth:
        t = self._replay_s()
        while self._recent and t - self._recent[0][0] > 1.0:
            self._recent.popleft()
        rates: dict[str, float] = {}
        for _, name in self._recent:
            rates[_WIRE_NAMES.get(name, name)] = rates.get(_WIRE_NAMES.get(name, name), 0.0) + 1.0
        age = None if self._last_hb_replay_s is None else (t - self._last_hb_replay_s) / self.speed
        total = self._received + self._lost
        return LinkHealth(connected=not self._closed, heartbeat_age_s=age, rates_hz=rates, received=self._received,
                          lost=self._lost, loss_pct=100.0 * self._lost / total if total else 0.0,
                          bad_bytes=self.reading.damaged_bytes, rx_bytes=self._rx_bytes,
                          ended=self.finished and not self.loop)

    def close(self) -> None:
        self._closed = True


_WIRE_NAMES = {
    "Heartbeat": "HEARTBEAT", "Attitude": "ATTITUDE", "ScaledImu": "SCALED_IMU", "ScaledPressure2": "SCALED_PRESSURE2",
    "LocalPositionNed": "LOCAL_POSITION_NED", "ServoOutputRaw": "SERVO_OUTPUT_RAW", "SysStatus": "SYS_STATUS",
    "VfrHud": "VFR_HUD", "StatusText": "STATUSTEXT", "CommandAck": "COMMAND_ACK", "ParamValue": "PARAM_VALUE",
}


def play_in_console(tlog: str | Path, *, speed: float = 1.0, vehicle=None,
                    source: tuple[int, int] | None = None) -> int:
    """Play a recorded flight of the vehicle at `source` through the console (read-only)."""
    from rov_hil.console.app import build_app

    link = ReplayLink(tlog, speed=speed, source=source)
    app = build_app(link, vehicle=vehicle, read_only=True)
    try:
        app.run()
    finally:
        app.stop_event.set()
        link.close()
    return int(app.return_code or 0)
