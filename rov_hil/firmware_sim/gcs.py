"""What a ground station asks the firmware when it connects, answered, and its message rates.

QGroundControl's initial connection asks, in order: MAV_CMD_REQUEST_MESSAGE (512) for
AUTOPILOT_VERSION (148), PROTOCOL_VERSION (300: skipped for an ArduPilot vehicle, and other
stations may ask), component metadata and the standard modes (the last three answered
UNSUPPORTED: the message definitions of the pymavlink this project frames with have no
PROTOCOL_VERSION, and the firmware has neither metadata nor standard modes; an UNSUPPORTED
ack lets the ground station move on at once, where silence would make it wait for its
timeout), the parameters (PARAM_REQUEST_LIST, answered by the board), then
the mission (MISSION_REQUEST_LIST, type 0) and, where AUTOPILOT_VERSION claims them, the
fence and rally lists. Alongside, it and MAVProxy ask for HOME_POSITION: REQUEST_MESSAGE
242, or MAV_CMD_GET_HOME_POSITION (410), which MAVProxy repeats every 2 s until a
HOME_POSITION arrives. Every such command gets a COMMAND_ACK, and an accepted request is
followed by its message. MAVSDK sets message rates with MAV_CMD_SET_MESSAGE_INTERVAL (511);
MAV_CMD_GET_MESSAGE_INTERVAL (510) answers with MESSAGE_INTERVAL. For an ArduPilot vehicle
MAVProxy and QGroundControl first try to download the parameters by MAVLink FTP: each FTP
request is refused at once (ftp_refusal).

The SYS_STATUS sensor bits say what the board really has (sensor_bits): MAVProxy reads an
unhealthy MAV_SYS_STATUS_GEOFENCE bit as "fence breach", so the fence bit is reported
healthy (there is no fence, so nothing is breached), never present.
"""

from __future__ import annotations

import math

import numpy as np

from rov_hil.sim.sensors import TELEMETRY_RATES_HZ
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MODES,
    AutopilotVersion,
    CommandLong,
    MessageInterval,
    Record,
    StatusText,
)

MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_GET_MESSAGE_INTERVAL = 510
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_PROTOCOL_VERSION = 519
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAV_CMD_REQUEST_MESSAGE = 512

MSG_AUTOPILOT_VERSION = 148
MSG_HOME_POSITION = 242
# Messages of the telemetry plan, sent once more on request (REQUEST_MESSAGE) and at the
# rate SET_MESSAGE_INTERVAL asks.
PLAN_MESSAGE_IDS = {0: "HEARTBEAT", 1: "SYS_STATUS", 26: "SCALED_IMU", 30: "ATTITUDE", 32: "LOCAL_POSITION_NED",
                    36: "SERVO_OUTPUT_RAW", 74: "VFR_HUD", 137: "SCALED_PRESSURE2", 141: "ALTITUDE"}
MAX_RATE_HZ = 50.0  # the sensors' sample rate: faster would only repeat samples
MAX_INTERVAL_US = 65_535_000  # the board keeps a period in 16-bit milliseconds
FIXED_RATE = ("HEARTBEAT",)  # the failsafes and every ground station's link supervision count on it

# MAV_PROTOCOL_CAPABILITY bits this firmware really has.
CAP_PARAM_FLOAT = 2  # parameter values travel as floats (the deprecated name of C_CAST)
CAP_MISSION_INT = 4  # missions as MISSION_ITEM_INT, up and down
CAP_COMMAND_INT = 8  # COMMAND_INT is handled as COMMAND_LONG is
CAP_SET_POSITION_TARGET_LOCAL_NED = 128  # GUIDED takes local NED targets
CAP_MAVLINK2 = 8192
CAP_PARAM_ENCODE_C_CAST = 131072  # integer parameters: their value cast to the float (as ArduPilot)
CAPABILITIES = (CAP_PARAM_FLOAT | CAP_MISSION_INT | CAP_COMMAND_INT | CAP_MAVLINK2 | CAP_PARAM_ENCODE_C_CAST
                | CAP_SET_POSITION_TARGET_LOCAL_NED)
# The HIL board has no position source: it stores missions but takes no local targets.
HIL_CAPABILITIES = CAPABILITIES & ~CAP_SET_POSITION_TARGET_LOCAL_NED

FIRMWARE_VERSION = (1, 0, 0)
FIRMWARE_VERSION_TYPE_OFFICIAL = 255

# MAV_SYS_STATUS_SENSOR bits.
S_GYRO, S_ACCEL, S_MAG, S_PRESSURE = 0x1, 0x2, 0x4, 0x8
S_POSITION = 0x80  # VISION_POSITION: the external positioning source of LOCAL_POSITION_NED
S_ATTITUDE = 0x800  # ATTITUDE_STABILIZATION
S_YAW = 0x1000  # YAW_POSITION: heading hold
S_Z = 0x2000  # Z_ALTITUDE_CONTROL: depth hold
S_XY = 0x4000  # XY_POSITION_CONTROL
S_MOTORS = 0x8000
S_GEOFENCE = 0x100000
S_AHRS = 0x200000
S_BATTERY = 0x2000000
S_PREARM = 0x10000000

_ATTITUDE_MODES = {MODES[m] for m in ("STABILIZE", "ALT_HOLD", "POSHOLD", "GUIDED", "AUTO", "SURFACE")}
_DEPTH_MODES = {MODES[m] for m in ("ALT_HOLD", "POSHOLD", "GUIDED", "AUTO", "SURFACE")}
_POSITION_MODES = {MODES[m] for m in ("POSHOLD", "GUIDED", "AUTO")}


def sensor_bits(*, has_position: bool, sensors_fresh: bool, armed: bool, custom_mode: int,
                prearm_ok: bool) -> tuple[int, int, int]:
    """SYS_STATUS (present, enabled, health) for the board's state.

    Present: the IMU (gyro, accelerometer, magnetometer), the depth sensor, the AHRS, the
    relays, the supply, the pre-arm checks, the heading and depth laws, and with a
    positioning source the position and its law. Enabled: the sensors, and the laws the
    current mode runs; the relays while armed. Healthy: the sensors while they deliver
    (in HIL: HIL_SENSOR fresh), everything else, and the fence bit (there is no fence).
    """
    sensors = S_GYRO | S_ACCEL | S_MAG | S_PRESSURE
    laws = S_ATTITUDE | S_YAW | S_Z | (S_XY if has_position else 0)
    present = sensors | S_AHRS | S_MOTORS | S_BATTERY | S_PREARM | laws | (S_POSITION if has_position else 0)
    enabled = sensors | S_AHRS | S_BATTERY | S_PREARM | (S_POSITION if has_position else 0)
    if custom_mode in _ATTITUDE_MODES:
        enabled |= S_ATTITUDE | S_YAW
    if custom_mode in _DEPTH_MODES:
        enabled |= S_Z
    if has_position and custom_mode in _POSITION_MODES:
        enabled |= S_XY
    if armed:
        enabled |= S_MOTORS
    health = present | S_GEOFENCE
    if not sensors_fresh:
        health &= ~(sensors | S_AHRS | (S_POSITION if has_position else 0))
    if not prearm_ok:
        health &= ~S_PREARM
    return present, enabled, health


def version_word(major: int, minor: int, patch: int, kind: int = FIRMWARE_VERSION_TYPE_OFFICIAL) -> int:
    """MAVLink's packed version: major, minor, patch, type, one byte each from the top."""
    return (major << 24) | (minor << 16) | (patch << 8) | kind


FTP_NAK = 129  # MAVLink FTP's negative reply
FTP_ERR_UNKNOWN_COMMAND = 7


def ftp_refusal(request: bytes) -> bytes | None:
    """The NAK of a MAVLink FTP request (this vehicle has no file system: every command is
    unknown to it), so a ground station that tries FTP first (MAVProxy's and QGroundControl's
    parameter download for ArduPilot) falls back at once instead of waiting out its timeout.
    None for a reply (an ACK or NAK is not answered)."""
    if len(request) < 12 or request[3] >= 128:
        return None
    seq = (int.from_bytes(request[0:2], "little") + 1) & 0xFFFF
    header = seq.to_bytes(2, "little") + bytes([request[2], FTP_NAK, 1, request[3], 0, 0]) + bytes(4)
    return (header + bytes([FTP_ERR_UNKNOWN_COMMAND])).ljust(251, b"\0")


def message_id(param: float) -> int | None:
    """A command's message-id parameter as a whole number, or None."""
    if not (math.isfinite(param) and 0 <= param < 1_000_000 and param == int(param)):
        return None
    return int(param)


class ConnectionAnswers:
    """The requests of a connecting ground station, and the message rates, for one Board.

    board needs: hil_sensors, plan (TelemetryPlan), home() -> HomePosition,
    plan_record(name) -> Record | None (one message of the telemetry plan, now).
    """

    def __init__(self, board) -> None:
        self.board = board

    @property
    def capabilities(self) -> int:
        return HIL_CAPABILITIES if self.board.hil_sensors else CAPABILITIES

    def autopilot_version(self) -> AutopilotVersion:
        return AutopilotVersion(self.capabilities, version_word(*FIRMWARE_VERSION), uid=1)

    def command(self, cmd: CommandLong) -> tuple[int, list[Record]] | None:
        """(result, records to send after the ACK) for a command of the connection, else None."""
        if cmd.command == MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(cmd.params[0])
        if cmd.command == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return MAV_RESULT_ACCEPTED, [self.autopilot_version()]
        if cmd.command == MAV_CMD_GET_HOME_POSITION:
            return MAV_RESULT_ACCEPTED, [self.board.home()]
        if cmd.command == MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(cmd.params[0], cmd.params[1])
        if cmd.command == MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = message_id(cmd.params[0])
            if msg_id is None:
                refusal = StatusText(MAV_SEVERITY_WARNING, f"Message {cmd.params[0]} not a message id")
                return MAV_RESULT_DENIED, [refusal]
            return MAV_RESULT_ACCEPTED, [MessageInterval(msg_id, self.interval_us(msg_id))]
        return None

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL's interval: > 0 sent that often, -1 stopped, 0 never sent."""
        name = PLAN_MESSAGE_IDS.get(msg_id)
        rates = self.board.plan.rates_hz
        if name not in rates:
            return 0
        return round(1e6 / rates[name]) if rates[name] > 0 else -1

    def _set_interval(self, id_param: float, interval_param: float) -> tuple[int, list[Record]]:
        msg_id = message_id(id_param)
        name = PLAN_MESSAGE_IDS.get(msg_id) if msg_id is not None else None
        rates = self.board.plan.rates_hz
        if name not in rates:
            words = f"{msg_id}" if msg_id is not None else str(id_param)  # as the board prints it
            return MAV_RESULT_UNSUPPORTED, [StatusText(MAV_SEVERITY_NOTICE, f"Message {words} not available")]
        if name in FIXED_RATE:
            return MAV_RESULT_DENIED, [StatusText(MAV_SEVERITY_WARNING, f"{name} stays at 1 Hz")]
        if interval_param == -1:
            rate = 0.0
        elif interval_param == 0:
            rate = TELEMETRY_RATES_HZ[name]
        elif math.isfinite(interval_param) and 0 < interval_param <= MAX_INTERVAL_US:
            if interval_param < 1e6 / MAX_RATE_HZ:
                return MAV_RESULT_DENIED, [StatusText(MAV_SEVERITY_WARNING, f"{name} at most {MAX_RATE_HZ:g} Hz")]
            # Whole milliseconds, as the board keeps them: its lroundf of a float32 quotient.
            rate = 1000.0 / math.floor(float(np.float32(interval_param) / np.float32(1000.0)) + 0.5)
        else:
            return MAV_RESULT_DENIED, [StatusText(MAV_SEVERITY_WARNING, f"Interval {interval_param:g} us not valid")]
        self.board.plan.set_rate(name, rate)
        return MAV_RESULT_ACCEPTED, []

    def _request_message(self, param1: float) -> tuple[int, list[Record]]:
        msg_id = message_id(param1)
        if msg_id == MSG_AUTOPILOT_VERSION:
            return MAV_RESULT_ACCEPTED, [self.autopilot_version()]
        if msg_id == MSG_HOME_POSITION:
            return MAV_RESULT_ACCEPTED, [self.board.home()]
        name = PLAN_MESSAGE_IDS.get(msg_id) if msg_id is not None else None
        record = self.board.plan_record(name) if name in self.board.plan.rates_hz else None
        if record is None:
            words = f"{msg_id}" if msg_id is not None else str(param1)  # as the board prints it
            return MAV_RESULT_UNSUPPORTED, [StatusText(MAV_SEVERITY_NOTICE, f"Message {words} not available")]
        return MAV_RESULT_ACCEPTED, [record]
