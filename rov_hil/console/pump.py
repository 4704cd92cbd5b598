"""The link loop of the console: poll, aggregate, record, and send the pilot's demand.

All link I/O happens here, in one thread (the console's worker), so the link needs no
locking and rendering can never block it. The UI hands commands over with `submit()` and
reads the aggregated VehicleState on its own timer.
"""

from __future__ import annotations

import queue
import threading
import time

from rov_hil.console.piloting import PilotInput
from rov_hil.console.state import VehicleState
from rov_hil.core.wear import OPS_PARAMS
from rov_hil.errors import UserError
from rov_hil.link.records import Link
from rov_hil.telemetry import (
    MAV_AUTOPILOT_INVALID,
    MAV_SEVERITY_WARNING,
    MAV_STATE_ACTIVE,
    MAV_TYPE_GCS,
    Heartbeat,
    ManualControl,
    ParamRequestRead,
    Record,
)

CONTROL_HZ = 20.0  # MANUAL_CONTROL rate (ArduSub expects >= 10 Hz of pilot input)
HEALTH_HZ = 5.0
WEAR_READ_S = 30.0  # wall seconds between reads of the vehicle's lifetime relay counts (RLY_OPS_*)

GCS_HEARTBEAT = Heartbeat(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)


class LinkPump:
    """One iteration of `step()` reads what arrived, folds it into the state and the
    recorder, then sends what is due. `run(stop)` loops until stop is set."""

    def __init__(
        self,
        link: Link,
        state: VehicleState,
        *,
        pilot: PilotInput | None = None,
        recorder=None,
        control_hz: float = CONTROL_HZ,
        heartbeat_hz: float | None = 1.0,
        health_hz: float = HEALTH_HZ,
        poll_timeout_s: float = 0.02,
        clock=time.monotonic,
    ) -> None:
        self.link = link
        self.state = state
        self.pilot = pilot  # None: read-only (a replay), nothing is sent
        self.recorder = recorder
        self.control_period_s = 1.0 / control_hz
        self.heartbeat_period_s = 1.0 / heartbeat_hz if heartbeat_hz else None
        self.health_period_s = 1.0 / health_hz
        self.poll_timeout_s = poll_timeout_s
        self._clock = clock
        self._outbox: queue.SimpleQueue[Record] = queue.SimpleQueue()
        self._next_control = self._next_heartbeat = self._next_health = self._next_wear_read = 0.0
        self._error_reported = False
        # figures for the benchmark and the tests
        self.iterations = 0
        self.frames_in = 0
        self.controls_sent = 0
        self.cpu_s = 0.0  # thread CPU spent in step()
        self.recorder_cpu_s = 0.0  # of which in the recorder

    def submit(self, record: Record) -> None:
        """Queue a record to send from the link thread (safe from any thread)."""
        if self.pilot is None:
            self.state.log_event(MAV_SEVERITY_WARNING, "read-only: nothing is sent to the vehicle")
            return
        self._outbox.put(record)

    def step(self) -> int:
        """One loop iteration; returns the number of frames received."""
        c0 = time.thread_time()
        timeout = self.poll_timeout_s
        if self.pilot is not None:  # wake for the next MANUAL_CONTROL: on time, not up to a poll late
            timeout = min(timeout, max(0.0, self._next_control - self._clock()))
        try:
            frames = self.link.poll(timeout)
            self._error_reported = False
        except (OSError, ValueError, UserError) as exc:  # port gone: keep the UI alive, health says why
            frames = []
            if not self._error_reported:
                self.state.log_event(MAV_SEVERITY_WARNING, f"link read failed: {exc}")
                self._error_reported = True
            time.sleep(self.poll_timeout_s)
        if frames:
            self.state.update_many([f.record for f in frames])
            if self.recorder is not None:
                r0 = time.thread_time()
                self.recorder.on_frames(frames)
                self.recorder_cpu_s += time.thread_time() - r0
        now = self._clock()
        if self.pilot is not None:
            while True:
                try:
                    rec = self._outbox.get_nowait()
                except queue.Empty:
                    break
                self._send(rec)
            urgent = self._take_urgent()
            if urgent or now >= self._next_control:
                self._send(self.pilot.manual_control(now))
                self.controls_sent += 1
                if now >= self._next_control:  # an urgent send comes on top of the steady rate
                    self._next_control = max(self._next_control + self.control_period_s, now)
            if now >= self._next_wear_read and self.state.heard_vehicle:
                # The lifetime counts; the rate between reads comes from SERVO_OUTPUT_RAW.
                for name in OPS_PARAMS:
                    self._send(ParamRequestRead(name), note=False)
                self._next_wear_read = now + WEAR_READ_S
            if self.heartbeat_period_s and now >= self._next_heartbeat:
                self._send(GCS_HEARTBEAT, note=False)
                self._next_heartbeat = max(self._next_heartbeat + self.heartbeat_period_s, now)
        if now >= self._next_health:
            self.state.set_health(self.link.health())
            self._next_health = now + self.health_period_s
        self.iterations += 1
        self.frames_in += len(frames)
        self.cpu_s += time.thread_time() - c0
        return len(frames)

    def _take_urgent(self) -> bool:
        """The pilot wants its demand out now (a gamepad vanished: neutral at once)."""
        take = getattr(self.pilot, "take_urgent", None)
        return bool(take is not None and take())

    def send_now(self, record: Record) -> None:
        """Send at once from the calling thread: only for the link thread itself."""
        self._send(record)

    def _send(self, record: Record, note: bool = True) -> None:
        try:
            self.link.send(record)
        except (OSError, ValueError, UserError) as exc:
            if not self._error_reported:
                self.state.log_event(MAV_SEVERITY_WARNING, f"link write failed: {exc}")
                self._error_reported = True
            return
        if note:
            self.state.note_sent(record)
            if self.recorder is not None and isinstance(record, ManualControl):
                self.recorder.note_sent(record)

    def run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self.step()
        if self.recorder is not None:
            self.recorder.drain()
