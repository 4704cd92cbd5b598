"""What the pilot sees, aggregated from telemetry records: pure, thread-safe, no UI.

The link worker calls `update(record)` for every received record and `note_sent(record)`
for what the console sends; the UI takes an immutable `snapshot()` at its own steady rate.
Times: `t_vehicle_s` is the vehicle's clock (from the messages); wall-clock times (`now_s`,
time.monotonic by default) stamp the message log and the heartbeat bookkeeping.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass

from rov_hil.core.servo import servo_us_to_level
from rov_hil.core.wear import OPS_PARAM_PREFIX, RELAY_NAMES, RelayBudget, WearTracker
from rov_hil.link.records import LinkHealth
from rov_hil.telemetry import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_RESULT_ACCEPTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MAV_STATE_CRITICAL,
    MAV_TYPE_GCS,
    MODES,
    SERVO_NEUTRAL_US,
    SERVO_SPAN_US,
    Attitude,
    CommandAck,
    CommandLong,
    Heartbeat,
    LocalPositionNed,
    ManualControl,
    MissionCurrent,
    NavControllerOutput,
    ParamValue,
    Record,
    ScaledPressure2,
    ServoOutputRaw,
    SetPositionTargetLocalNed,
    StatusText,
    SysStatus,
    VfrHud,
)

THRUSTER_NAMES = ("port", "starboard", "vertical")
TRACK_POINTS = 600  # top-down track: last 60 s of LOCAL_POSITION_NED at 10 Hz
MESSAGE_LINES = 200
DEPTH_RATE_WINDOW_S = 0.6

COMMAND_NAMES = {MAV_CMD_COMPONENT_ARM_DISARM: "arm/disarm", MAV_CMD_DO_SET_MODE: "set mode"}
RESULT_NAMES = {0: "accepted", 1: "temporarily rejected", 2: "denied", 3: "unsupported", 4: "failed",
                5: "in progress", 6: "cancelled"}


@dataclass(frozen=True)
class LogLine:
    """One line of the message log: STATUSTEXT from the vehicle or an event of the console."""

    t_wall_s: float
    severity: int  # MAV_SEVERITY_*
    text: str
    source: str = "vehicle"  # "vehicle" (STATUSTEXT) or "console"


@dataclass(frozen=True)
class RelayWear:
    """Each physical relay's count (the vehicle's lifetime counter when read, else this
    session's) and its rate over the last minute, and the warning when a rate would wear a
    relay out before the set number of flight hours."""

    counts: tuple[int, ...]  # in RELAY_NAMES order
    per_min: tuple[float, ...]
    lifetime: bool  # counts are the vehicle's RLY_OPS_* (True) or seen since the console started (False)
    warning: str | None = None
    warn_h: float = 0.0


@dataclass(frozen=True)
class Snapshot:
    """An immutable view of the vehicle for one redraw."""

    seq: int = 0  # bumped by every update: unchanged seq, nothing to redraw
    t_vehicle_s: float | None = None
    # HEARTBEAT
    heard_vehicle: bool = False
    armed: bool = False
    mode: str = "—"
    system_status: int = 0
    failsafe: bool = False
    # ATTITUDE
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    rates_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    have_attitude: bool = False
    heading_deg: float | None = None
    # depth (SCALED_PRESSURE2)
    depth_m: float | None = None
    depth_rate_m_s: float | None = None  # positive = descending
    depth_target_m: float | None = None
    # LOCAL_POSITION_NED (absent on hardware without external positioning)
    position_ned_m: tuple[float, float, float] | None = None
    velocity_ned_m_s: tuple[float, float, float] | None = None
    track_ne: tuple[tuple[float, float], ...] = ()
    # MISSION_CURRENT / NAV_CONTROLLER_OUTPUT (AUTO, GUIDED, POSHOLD)
    mission_seq: int | None = None
    mission_total: int | None = None
    xtrack_m: float | None = None
    wp_dist_m: float | None = None
    # SERVO_OUTPUT_RAW
    servo_us: tuple[int, int, int] | None = None
    relay_wear: RelayWear | None = None  # from SERVO_OUTPUT_RAW and the RLY_OPS_* parameters
    # SYS_STATUS
    battery_V: float | None = None
    current_A: float | None = None
    errors_comm: int = 0
    drop_rate_comm: int = 0
    # the console's side
    demand: ManualControl | None = None
    health: LinkHealth | None = None
    link_lost: bool = True
    messages: tuple[LogLine, ...] = ()
    message_seq: int = 0  # number of log lines ever added

    @property
    def relay_levels(self) -> tuple[int, int, int] | None:
        if self.servo_us is None:
            return None
        return tuple(1 if s > 1700 else -1 if s < 1300 else 0 for s in self.servo_us)  # type: ignore[return-value]

    @property
    def thruster_voltages_V(self) -> tuple[float, float, float] | None:
        """Thruster voltage = (servo_raw - 1500) / 400 * supply (ROV-LINK.md)."""
        if self.servo_us is None or self.battery_V is None:
            return None
        return tuple((s - SERVO_NEUTRAL_US) / SERVO_SPAN_US * self.battery_V for s in self.servo_us)  # type: ignore[return-value]

    @property
    def body_velocity_m_s(self) -> tuple[float, float] | None:
        """Forward and starboard speed: NED horizontal velocity turned by the heading."""
        if self.velocity_ned_m_s is None:
            return None
        vn, ve, _ = self.velocity_ned_m_s
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (c * vn + s * ve, -s * vn + c * ve)


class VehicleState:
    """Aggregates records into what the console shows; safe to update from one thread and
    snapshot from another."""

    def __init__(self, *, clock=time.monotonic, relay_budget: RelayBudget | None = None,
                 warn_life_h: float | None = None) -> None:
        self._clock = clock
        self.wear = WearTracker(budget=relay_budget)
        # warn when a relay's rate would use up its rated operations within this many flight hours
        self.warn_life_h = warn_life_h if warn_life_h is not None else self.wear.budget.target_life_h
        self._warned = False
        self._lock = threading.Lock()
        self._s: dict = {}
        self._seq = 0
        self._messages: deque[LogLine] = deque(maxlen=MESSAGE_LINES)
        self._message_seq = 0
        self._track: deque[tuple[float, float]] = deque(maxlen=TRACK_POINTS)
        self._depths: deque[tuple[float, float]] = deque()
        self._last_hb: Heartbeat | None = None
        self._pilot_vertical = False
        self._t_vehicle: float | None = None

    # -- updates (link worker) ------------------------------------------------------------

    def update(self, record: Record) -> None:
        """Fold one received record into the state."""
        with self._lock:
            self._update(record)
            self._seq += 1

    def update_many(self, records) -> None:
        with self._lock:
            for r in records:
                self._update(r)
            self._seq += 1

    def note_sent(self, record: Record) -> None:
        """Something the console sent (pilot demand, commands, targets)."""
        with self._lock:
            s = self._s
            if isinstance(record, ManualControl):
                s["demand"] = record
                self._pilot_vertical = record.z != 500
                if self._pilot_vertical and s.get("mode") == "ALT_HOLD" and s.get("depth_m") is not None:
                    s["depth_target_m"] = s["depth_m"]  # ArduSub: the hold depth follows the stick
            elif isinstance(record, SetPositionTargetLocalNed):
                s["depth_target_m"] = record.z_m
            elif isinstance(record, CommandLong):
                if record.command == MAV_CMD_COMPONENT_ARM_DISARM:
                    word = "ARM" if record.params[0] >= 0.5 else "DISARM"
                    self._log(MAV_SEVERITY_NOTICE, f"sent: {word}", "console")
                elif record.command == MAV_CMD_DO_SET_MODE:
                    name = {v: k for k, v in MODES.items()}.get(int(record.params[1]), str(int(record.params[1])))
                    self._log(MAV_SEVERITY_NOTICE, f"sent: mode {name}", "console")
            self._seq += 1

    def set_health(self, health: LinkHealth) -> None:
        with self._lock:
            lost = health.link_lost
            was_lost = self._s.get("link_lost", None)
            if not lost and not self._s.get("ever_linked"):
                self._s["ever_linked"] = True
                self._log(MAV_SEVERITY_INFO, "link up: vehicle heard", "console")
            elif was_lost is not None and lost != was_lost:
                if lost:
                    age = health.heartbeat_age_s
                    why = (
                        "disconnected"
                        if not health.connected
                        else ("no vehicle heartbeat" if age is None else f"no heartbeat for {age:.1f} s")
                    )
                    self._log(MAV_SEVERITY_CRITICAL, f"LINK LOST: {why}", "console")
                else:
                    self._log(MAV_SEVERITY_NOTICE, "link regained", "console")
            self._s["link_lost"] = lost
            self._s["health"] = health
            self._seq += 1

    def log_event(self, severity: int, text: str) -> None:
        """A console event for the message log (commands, errors)."""
        with self._lock:
            self._log(severity, text, "console")
            self._seq += 1

    def _log(self, severity: int, text: str, source: str) -> None:
        self._messages.append(LogLine(self._clock(), severity, text, source))
        self._message_seq += 1

    def _update(self, r: Record) -> None:
        s = self._s
        if isinstance(r, Attitude):
            self._t_vehicle = r.time_boot_ms / 1000.0
            s.update(
                roll_rad=r.roll_rad,
                pitch_rad=r.pitch_rad,
                yaw_rad=r.yaw_rad,
                have_attitude=True,
                rates_rad_s=(r.rollspeed_rad_s, r.pitchspeed_rad_s, r.yawspeed_rad_s),
            )
            # ATTITUDE is finer and faster than VFR_HUD's whole degrees at 5 Hz.
            s["heading_deg"] = math.degrees(r.yaw_rad) % 360.0
        elif isinstance(r, ScaledPressure2):
            t = r.time_boot_ms / 1000.0
            self._t_vehicle = t
            depth = r.depth_m
            s["depth_m"] = depth
            d = self._depths
            if d and t < d[-1][0]:
                d.clear()  # vehicle clock reset
            d.append((t, depth))
            while d and t - d[0][0] > DEPTH_RATE_WINDOW_S:
                d.popleft()
            if len(d) >= 2 and d[-1][0] - d[0][0] >= 0.15:
                s["depth_rate_m_s"] = (d[-1][1] - d[0][1]) / (d[-1][0] - d[0][0])
            if s.get("mode") == "ALT_HOLD" and (s.get("depth_target_m") is None or self._pilot_vertical):
                s["depth_target_m"] = depth
        elif isinstance(r, LocalPositionNed):
            self._t_vehicle = r.time_boot_ms / 1000.0
            s["position_ned_m"] = (r.x_m, r.y_m, r.z_m)
            s["velocity_ned_m_s"] = (r.vx_m_s, r.vy_m_s, r.vz_m_s)
            tr = self._track
            if not tr or math.hypot(r.x_m - tr[-1][0], r.y_m - tr[-1][1]) >= 0.01:
                tr.append((r.x_m, r.y_m))
        elif isinstance(r, MissionCurrent):
            s["mission_seq"], s["mission_total"] = r.seq, r.total
        elif isinstance(r, NavControllerOutput):
            s["xtrack_m"], s["wp_dist_m"] = r.xtrack_error_m, float(r.wp_dist_m)
            if s.get("mode") in ("AUTO", "GUIDED", "POSHOLD") and s.get("depth_m") is not None:
                s["depth_target_m"] = s["depth_m"] + r.alt_error_m
        elif isinstance(r, ServoOutputRaw):
            s["servo_us"] = tuple(r.servo_us[:3]) + (SERVO_NEUTRAL_US,) * (3 - len(r.servo_us[:3]))
            self.wear.levels(r.time_usec / 1e6, [servo_us_to_level(us) for us in s["servo_us"]])
            self._note_wear()
        elif isinstance(r, ParamValue):
            if r.param_id.startswith(OPS_PARAM_PREFIX):
                self.wear.set_lifetime(r.param_id[len(OPS_PARAM_PREFIX) :], r.value)
        elif isinstance(r, SysStatus):
            s["battery_V"] = r.voltage_V
            s["current_A"] = r.current_battery_cA / 100.0 if r.current_battery_cA >= 0 else None
            s["errors_comm"] = r.errors_comm
            s["drop_rate_comm"] = r.drop_rate_comm
        elif isinstance(r, VfrHud):
            if not s.get("have_attitude"):
                s["heading_deg"] = float(r.heading_deg)
        elif isinstance(r, Heartbeat):
            if r.type == MAV_TYPE_GCS:
                return
            self._heartbeat(r)
        elif isinstance(r, StatusText):
            self._log(r.severity, r.text, "vehicle")
        elif isinstance(r, CommandAck):
            name = COMMAND_NAMES.get(r.command, f"command {r.command}")
            result = RESULT_NAMES.get(r.result, f"result {r.result}")
            sev = MAV_SEVERITY_INFO if r.result == MAV_RESULT_ACCEPTED else MAV_SEVERITY_WARNING
            self._log(sev, f"{name}: {result}", "console")

    def _note_wear(self) -> None:
        """Log the relay-wear warning when it starts (the panel and banner show it while it lasts)."""
        warning = self.wear.warning(self.warn_life_h)
        if warning is not None and not self._warned:
            self._log(MAV_SEVERITY_CRITICAL, warning, "console")
        elif warning is None and self._warned:
            self._log(MAV_SEVERITY_NOTICE, "relay wear back within the budget", "console")
        self._warned = warning is not None

    def _relay_wear(self) -> RelayWear | None:
        w = self.wear
        if w._t_last is None:
            return None
        counts = w.lifetime_counts()
        return RelayWear(
            tuple(counts[n] for n in RELAY_NAMES),
            tuple(w.per_min(n) for n in RELAY_NAMES),
            w.lifetime is not None,
            w.warning(self.warn_life_h),
            self.warn_life_h,
        )

    def _heartbeat(self, r: Heartbeat) -> None:
        s = self._s
        prev = self._last_hb
        failsafe = r.system_status == MAV_STATE_CRITICAL
        s.update(heard_vehicle=True, armed=r.armed, mode=r.mode_name, system_status=r.system_status, failsafe=failsafe)
        if prev is not None:
            if failsafe and prev.system_status != MAV_STATE_CRITICAL:
                self._log(MAV_SEVERITY_CRITICAL, "FAILSAFE: vehicle reports CRITICAL", "console")
            elif prev.system_status == MAV_STATE_CRITICAL and not failsafe:
                self._log(MAV_SEVERITY_NOTICE, "failsafe cleared", "console")
            if prev.armed != r.armed:
                self._log(MAV_SEVERITY_NOTICE, "vehicle ARMED" if r.armed else "vehicle DISARMED", "console")
            if prev.custom_mode != r.custom_mode:
                self._log(MAV_SEVERITY_INFO, f"mode {r.mode_name}", "console")
        if r.mode_name == "ALT_HOLD":
            if prev is None or prev.custom_mode != r.custom_mode:
                s["depth_target_m"] = s.get("depth_m")
        elif r.mode_name == "SURFACE":
            s["depth_target_m"] = 0.0
        elif r.mode_name != "GUIDED":
            s["depth_target_m"] = None
        self._last_hb = r

    # -- reading (UI) ---------------------------------------------------------------------

    @property
    def seq(self) -> int:
        return self._seq

    @property
    def heard_vehicle(self) -> bool:
        return bool(self._s.get("heard_vehicle"))

    def snapshot(self) -> Snapshot:
        with self._lock:
            s = self._s
            return Snapshot(
                seq=self._seq,
                t_vehicle_s=self._t_vehicle,
                heard_vehicle=s.get("heard_vehicle", False),
                armed=s.get("armed", False),
                mode=s.get("mode", "—"),
                system_status=s.get("system_status", 0),
                failsafe=s.get("failsafe", False),
                roll_rad=s.get("roll_rad", 0.0),
                pitch_rad=s.get("pitch_rad", 0.0),
                yaw_rad=s.get("yaw_rad", 0.0),
                rates_rad_s=s.get("rates_rad_s", (0.0, 0.0, 0.0)),
                have_attitude=s.get("have_attitude", False),
                heading_deg=s.get("heading_deg"),
                depth_m=s.get("depth_m"),
                depth_rate_m_s=s.get("depth_rate_m_s"),
                depth_target_m=s.get("depth_target_m"),
                position_ned_m=s.get("position_ned_m"),
                velocity_ned_m_s=s.get("velocity_ned_m_s"),
                track_ne=tuple(self._track),
                servo_us=s.get("servo_us"),
                relay_wear=self._relay_wear(),
                mission_seq=s.get("mission_seq") if s.get("mode") == "AUTO" else None,
                mission_total=s.get("mission_total"),
                xtrack_m=s.get("xtrack_m") if s.get("mode") in ("AUTO", "GUIDED", "POSHOLD") else None,
                wp_dist_m=s.get("wp_dist_m") if s.get("mode") in ("AUTO", "GUIDED", "POSHOLD") else None,
                battery_V=s.get("battery_V"),
                current_A=s.get("current_A"),
                errors_comm=s.get("errors_comm", 0),
                drop_rate_comm=s.get("drop_rate_comm", 0),
                demand=s.get("demand"),
                health=s.get("health"),
                link_lost=s.get("link_lost", True),
                messages=tuple(self._messages),
                message_seq=self._message_seq,
            )


__all__ = ["THRUSTER_NAMES", "LogLine", "RelayWear", "Snapshot", "VehicleState"]
