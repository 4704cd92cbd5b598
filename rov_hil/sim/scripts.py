"""Named manoeuvres flown over a live link (`hil run --sim --script NAME`, or a real board).

Unlike `hil sim --manoeuvre`, which measures the model's true track, these see only what
the vehicle reports, as an operator at the pool would: metrics come from telemetry.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from rov_hil.control.mission import survey_errors
from rov_hil.core.servo import servo_us_to_level
from rov_hil.core.wear import RelayBudget, WearReport, wear_from_levels
from rov_hil.errors import UserError
from rov_hil.link.mission_protocol import upload_mission
from rov_hil.sim.manoeuvres import Metric, survey_mission, wear_metrics
from rov_hil.sim.tasks import TASKS
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    Attitude,
    Heartbeat,
    LocalPositionNed,
    MissionCurrent,
    ScaledPressure2,
    ServoOutputRaw,
    StatusText,
)

SCRIPTS: dict[str, str] = {
    "straight": "straight run: full forward for 20 s, then 10 s neutral (MANUAL)",
    "turn": "turn: full yaw to starboard for 10 s (MANUAL)",
    "dive": "dive: full down 6 s, neutral 3 s, full up 6 s (MANUAL)",
    "depth_hold": "depth hold (ALT_HOLD): stick down 0.8 m (easing off for the last 0.2), let go, hold 40 s",
    "heading_hold": "heading hold: STABILIZE at half forward demand for 60 s, RMSE from 20 s on",
    "survey": "lawnmower survey (AUTO): upload 4 lanes of 10 m, 2 m apart, at 1.5 m depth, fly it",
}


SURVEY_LIMIT_S = 240.0  # as `hil sim --manoeuvre survey`


class _Recorder:
    """Collects the vehicle's telemetry (on its own clock) while a script flies."""

    def __init__(self, on_frames: Callable[[list], None] | None = None) -> None:
        self.on_frames = on_frames  # e.g. the run's 3D recorder
        self.mission_seq = -1  # the highest MISSION_CURRENT seen
        self.pos: list[tuple[float, float, float, float]] = []
        self.depth: list[tuple[float, float]] = []
        self.yaw: list[tuple[float, float]] = []
        self.servo: list[tuple[float, tuple[int, ...]]] = []  # (vehicle time, relay levels) of SERVO_OUTPUT_RAW
        self.vehicle_s: float | None = None  # the vehicle's clock: the latest stamp it reported
        self.armed: bool | None = None  # as the vehicle's HEARTBEAT last said
        self.last_text = ""  # the vehicle's latest STATUSTEXT (a failsafe says why it disarmed)

    def take(self, frames) -> None:
        if self.on_frames is not None and frames:
            self.on_frames(frames)
        for f in frames:
            r = f.record
            if f.src_system != 1:
                continue
            stamp = getattr(r, "time_boot_ms", None)
            if stamp is not None and (self.vehicle_s is None or stamp / 1000.0 > self.vehicle_s):
                self.vehicle_s = stamp / 1000.0
            if isinstance(r, Heartbeat):
                self.armed = r.armed
            elif isinstance(r, StatusText):
                self.last_text = r.text
            elif isinstance(r, LocalPositionNed):
                self.pos.append((r.time_boot_ms / 1000.0, r.x_m, r.y_m, r.z_m))
            elif isinstance(r, MissionCurrent):
                self.mission_seq = max(self.mission_seq, r.seq)
            elif isinstance(r, ScaledPressure2):
                self.depth.append((r.time_boot_ms / 1000.0, r.depth_m))
            elif isinstance(r, Attitude):
                self.yaw.append((r.time_boot_ms / 1000.0, r.yaw_rad))
            elif isinstance(r, ServoOutputRaw):
                self.servo.append((r.time_usec / 1e6, tuple(servo_us_to_level(us) for us in r.servo_us[:3])))

    def wear(self, t0_s: float, t1_s: float | None = None, budget: RelayBudget | None = None) -> WearReport:
        """Relay operations between two vehicle times, from SERVO_OUTPUT_RAW alone (it is sent at
        every relay change); the level in force at t0 is the starting state."""
        rows = sorted(self.servo)
        t1_s = rows[-1][0] if t1_s is None and rows else (t1_s if t1_s is not None else t0_s)
        before = [lv for t, lv in rows if t < t0_s][-1:]
        inside = [(t, lv) for t, lv in rows if t0_s <= t <= t1_s]
        times = [t0_s] + [t for t, _ in inside] + [t1_s]
        levels = (before or [inside[0][1] if inside else (0, 0, 0)]) + [lv for _, lv in inside]
        levels.append(levels[-1])
        return wear_from_levels(times, levels, budget)


# A script waits this many wall seconds beyond its stretch at the asked speed for the
# vehicle's clock before it gives up (a firmware starved of CPU runs slow, not wrong).
CLOCK_PATIENCE_S = 30.0


def _fly(link, rec: _Recorder, vehicle_s: float, speed: float, manual=None, until: Callable[[], bool] | None = None):
    """Fly for vehicle_s seconds of the VEHICLE's clock (the stamps of its telemetry, from the
    first one read here: commands in between may have read some), sending the stick every
    50 ms of wall time. Timed on the wall clock, a stretch was as long as the firmware
    managed at the asked speed: where the machine is busy it falls behind its clock, and
    a 30 s hold became less flight, with the transient a larger part of the window."""
    wall_start = time.monotonic()
    wall_limit = wall_start + vehicle_s / speed * 10.0 + CLOCK_PATIENCE_S
    start = None
    rec.vehicle_s = None
    was_armed = rec.armed
    next_manual = 0.0
    while True:
        now = time.monotonic()
        if manual is not None and now >= next_manual:
            link.manual_control(*manual)
            next_manual = now + 0.05
        rec.take(link.poll(0.01))
        if was_armed and rec.armed is False:
            # The script never disarms mid-stretch: a failsafe did, and the rest would be a
            # flight of a vehicle sitting still, measured as if it flew.
            said = f": {rec.last_text}" if rec.last_text else ""
            raise UserError(f"script: the vehicle disarmed at {rec.vehicle_s or 0.0:.1f} s{said}")
        was_armed = rec.armed if rec.armed is not None else was_armed
        if start is None:
            start = rec.vehicle_s  # the first stamp: the stretch starts there
        if until is not None and until():
            return
        if start is not None and rec.vehicle_s - start >= vehicle_s:
            return
        if now > wall_limit:
            raise UserError(f"script: the vehicle's clock did not advance {vehicle_s:g} s in "
                            f"{now - wall_start:.0f} s of wall time "
                            f"(telemetry stopped, or --speed {speed:g} is far beyond this machine)")


def _require(ack, what: str) -> None:
    if ack.result != MAV_RESULT_ACCEPTED:
        raise UserError(f"script: the vehicle refused {what} (result {ack.result})")


def run_script(link, name: str, *, speed: float = 1.0, print_fn=print,
               on_frames: Callable[[list], None] | None = None) -> list[Metric]:
    """Fly a named script over a connected link; print and return its metrics. on_frames sees
    every frame read (the run's recorder)."""
    if name not in SCRIPTS:
        raise UserError(f"unknown script '{name}'; choose one of: {', '.join(SCRIPTS)}")
    rec = _Recorder(on_frames)
    print_fn(f"{name}: {SCRIPTS[name]}")
    _require(link.set_mode("MANUAL"), "MANUAL")
    mission = survey_mission() if name == "survey" else None
    if mission is not None:
        # Uploaded before arming: armed in MANUAL, the pilot-input failsafe would disarm the
        # vehicle while a slow link (or a fast vehicle clock) is still busy with the upload.
        upload_mission(link, mission)
    _require(link.arm(), "arming")
    metrics: list[Metric] = []
    try:
        if name == "straight":
            _fly(link, rec, 20.0, speed, manual=(1000, 0, 500, 0))
            p = np.array(rec.pos)
            late = p[p[:, 0] > p[0, 0] + 15]
            v = np.hypot(np.diff(late[:, 1]), np.diff(late[:, 2])).sum() / max(late[-1, 0] - late[0, 0], 1e-9)
            metrics.append(Metric("steady speed", float(v), "m/s"))
            _fly(link, rec, 10.0, speed, manual=(0, 0, 500, 0))
            p = np.array(rec.pos)
            metrics.append(Metric("run distance", float(np.hypot(p[-1, 1] - p[0, 1], p[-1, 2] - p[0, 2])), "m"))
            metrics += wear_metrics(rec.wear(p[0, 0], p[-1, 0]))
        elif name == "turn":
            _fly(link, rec, 10.0, speed, manual=(0, 0, 500, 1000))
            y = np.array(rec.yaw)
            late = y[y[:, 0] > y[0, 0] + 5]
            rate = np.diff(np.unwrap(late[:, 1])).sum() / max(late[-1, 0] - late[0, 0], 1e-9)
            metrics.append(Metric("steady yaw rate", math.degrees(rate), "deg/s"))
            metrics += wear_metrics(rec.wear(y[0, 0], y[-1, 0]))
        elif name == "dive":
            _fly(link, rec, 6.0, speed, manual=(0, 0, 0, 0))
            d = np.array(rec.depth)
            half = len(d) // 2
            rate_m_s = float((d[-1, 1] - d[half, 1]) / (d[-1, 0] - d[half, 0]))
            metrics.append(Metric("descent rate", rate_m_s, "m/s"))
            _fly(link, rec, 3.0, speed, manual=(0, 0, 500, 0))
            _fly(link, rec, 6.0, speed, manual=(0, 0, 1000, 0))
            metrics.append(Metric("maximum depth", float(np.max(np.array(rec.depth)[:, 1])), "m"))
            metrics += wear_metrics(rec.wear(rec.depth[0][0], rec.depth[-1][0]))
        elif name == "depth_hold":
            # ALT_HOLD as a pilot uses it: stick down until 0.8 m deeper, let go, hold 40 s.
            _fly(link, rec, 1.0, speed)
            _require(link.set_mode("ALT_HOLD"), "ALT_HOLD")
            start = rec.depth[-1][1]
            _fly(link, rec, 20.0, speed, manual=(0, 0, 0, 0), until=lambda: rec.depth[-1][1] >= start + 0.6)
            # the last 0.2 m at a quarter stick, as a pilot eases off: a slow arrival, no overshoot
            _fly(link, rec, 20.0, speed, manual=(0, 0, 375, 0), until=lambda: rec.depth[-1][1] >= start + 0.8)
            seen_s = rec.depth[-1][0]  # vehicle time when the script let go (it acts a little later)
            _fly(link, rec, 40.0, speed, manual=(0, 0, 500, 0))
            # The hold's target is the depth where the vehicle took the neutral stick: the moment
            # its vertical relay first left "down" after the script let go (on the vehicle's
            # clock: the link's latency, in vehicle seconds, grows with --speed and is no error).
            t0 = next((t for t, lv in sorted(rec.servo) if t >= seen_s and lv[2] != 1), seen_s)
            d = np.array(rec.depth)
            # ... and the depth the autopilot held is the last pressure sample it had by then
            target = float(d[max(0, np.searchsorted(d[:, 0], t0, side="right") - 1), 1])
            d = d[d[:, 0] >= t0]
            err = d[:, 1] - target
            outside = np.nonzero(np.abs(err) > 0.05)[0]
            settle = float(d[outside[-1], 0] - t0) if len(outside) else 0.0
            steady = err[d[:, 0] > t0 + 20]
            metrics += [
                Metric("settling time", settle, "s"),
                Metric("steady depth error", float(np.mean(np.abs(steady))), "m"),
                Metric("depth RMSE", float(np.sqrt(np.mean(steady**2))), "m"),
                *wear_metrics(rec.wear(t0, d[-1, 0])),
            ]
        elif name == "heading_hold":
            _fly(link, rec, 1.0, speed)
            target = rec.yaw[-1][1]
            _require(link.set_mode("STABILIZE"), "STABILIZE")
            t0 = rec.yaw[-1][0]
            # The task's timing (`hil sim --manoeuvre heading_hold`, what `hil tune` tunes): the
            # same window, since a trim that learns holds closer the longer it has flown.
            task = TASKS["heading_hold"]
            _fly(link, rec, task.duration_s, speed, manual=(500, 0, 500, 0))
            y = np.array(rec.yaw)
            err = np.degrees((y[y[:, 0] > t0 + task.steady_after_s, 1] - target + np.pi) % (2 * np.pi) - np.pi)
            metrics += [
                Metric("steady heading error", float(np.mean(np.abs(err))), "deg"),
                Metric("heading RMSE", float(np.sqrt(np.mean(err**2))), "deg"),
                *wear_metrics(rec.wear(t0, y[-1, 0])),
            ]
        else:  # survey: the mission and the metrics of `hil sim --manoeuvre survey` (README's table)
            _require(link.set_mode("AUTO"), "AUTO")
            _fly(link, rec, 0.2, speed)
            t0 = rec.pos[-1][0]
            last = mission.waypoints[-1]

            def arrived() -> bool:  # at the last waypoint, having passed the others
                _, n, e, _ = rec.pos[-1]
                return (
                    rec.mission_seq >= len(mission.waypoints) - 1
                    and math.hypot(n - last.north_m, e - last.east_m) <= last.acceptance_radius_m
                )

            _fly(link, rec, SURVEY_LIMIT_S, speed, until=arrived)
            done = arrived()
            flown_s = rec.pos[-1][0] - t0
            p = np.array(rec.pos)
            p = p[p[:, 0] >= t0]
            xte, depth_err, _ = survey_errors(
                np.column_stack([p[:, 0], p[:, 1], p[:, 2], p[:, 3], np.zeros(len(p))]), mission
            )
            nan = float("nan")
            metrics += [
                Metric("cross-track RMSE", float(np.sqrt(np.mean(xte**2))) if len(xte) else nan, "m"),
                Metric("maximum cross-track error", float(np.max(np.abs(xte))) if len(xte) else nan, "m"),
                Metric("depth RMSE", float(np.sqrt(np.mean(depth_err**2))) if len(depth_err) else nan, "m"),
                Metric("survey time", flown_s if done else float("inf"), "s"),
                *wear_metrics(rec.wear(t0, t0 + flown_s)),
            ]
            if not done:
                print_fn(f"note: the survey did not finish within {SURVEY_LIMIT_S:.0f} s")
    finally:
        link.disarm()
    for m in metrics:
        print_fn(m.line())
    return metrics
