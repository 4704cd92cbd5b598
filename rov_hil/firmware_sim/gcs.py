"""What a ground station asks the firmware when it connects, answered.

QGroundControl's initial connection asks, in order: MAV_CMD_REQUEST_MESSAGE (512) for
AUTOPILOT_VERSION (148) and PROTOCOL_VERSION (300), component metadata and the standard
modes (all three answered UNSUPPORTED: the message definitions of the pymavlink this project
frames with have no PROTOCOL_VERSION, and the firmware has neither metadata nor standard
modes; an UNSUPPORTED ack lets the ground station move on at once, where silence would make
it wait for its timeout), the parameters
(PARAM_REQUEST_LIST, answered by the board), then the mission (MISSION_REQUEST_LIST, type
0) and, where AUTOPILOT_VERSION claims them, the fence and rally lists. Alongside, it and
MAVProxy ask for HOME_POSITION: REQUEST_MESSAGE 242, or MAV_CMD_GET_HOME_POSITION (410),
which MAVProxy repeats every 2 s until a HOME_POSITION arrives. Every such command gets a
COMMAND_ACK, and an accepted request is followed by its message.

The SYS_STATUS sensor bits say what the board really has (sensor_bits): MAVProxy reads an
unhealthy MAV_SYS_STATUS_GEOFENCE bit as "fence breach", so the fence bit is reported
healthy (there is no fence, so nothing is breached), never present.
"""

from __future__ import annotations

from rov_hil.telemetry import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_UNSUPPORTED,
    MODES,
    AutopilotVersion,
    CommandLong,
    MissionCount,
    MissionItemInt,
    MissionRequestInt,
    MissionRequestList,
    Record,
)

MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_REQUEST_PROTOCOL_VERSION = 519
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAV_CMD_REQUEST_MESSAGE = 512

MSG_AUTOPILOT_VERSION = 148
MSG_HOME_POSITION = 242
# Messages of the telemetry plan, sent once more on request (REQUEST_MESSAGE).
PLAN_MESSAGE_IDS = {0: "HEARTBEAT", 1: "SYS_STATUS", 26: "SCALED_IMU", 30: "ATTITUDE", 32: "LOCAL_POSITION_NED",
                    36: "SERVO_OUTPUT_RAW", 74: "VFR_HUD", 137: "SCALED_PRESSURE2"}

# MAV_PROTOCOL_CAPABILITY bits this firmware really has.
CAP_PARAM_FLOAT = 2  # parameters are REAL32 values
CAP_MISSION_INT = 4  # missions as MISSION_ITEM_INT, up and down
CAP_SET_POSITION_TARGET_LOCAL_NED = 128  # GUIDED takes local NED targets
CAP_MAVLINK2 = 8192
CAPABILITIES = CAP_PARAM_FLOAT | CAP_MISSION_INT | CAP_SET_POSITION_TARGET_LOCAL_NED | CAP_MAVLINK2
# The HIL board has no position source: no missions, no local targets (ROV-LINK.md).
HIL_CAPABILITIES = CAP_PARAM_FLOAT | CAP_MAVLINK2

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


class ConnectionAnswers:
    """The requests of a connecting ground station, for one Board.

    board needs: hil_sensors, home() -> HomePosition, mission_items() -> list[MissionItemInt],
    plan_record(name) -> Record | None (one message of the telemetry plan, now).
    """

    def __init__(self, board) -> None:
        self.board = board
        self._download: list[MissionItemInt] = []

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
        if cmd.command == MAV_CMD_REQUEST_PROTOCOL_VERSION:
            return MAV_RESULT_UNSUPPORTED, []  # no PROTOCOL_VERSION in the message definitions
        if cmd.command == MAV_CMD_GET_HOME_POSITION:
            return MAV_RESULT_ACCEPTED, [self.board.home()]
        return None

    def _request_message(self, param1: float) -> tuple[int, list[Record]]:
        try:
            msg_id = int(param1)
        except (TypeError, ValueError, OverflowError):
            return MAV_RESULT_UNSUPPORTED, []
        if msg_id == MSG_AUTOPILOT_VERSION:
            return MAV_RESULT_ACCEPTED, [self.autopilot_version()]
        if msg_id == MSG_HOME_POSITION:
            return MAV_RESULT_ACCEPTED, [self.board.home()]
        name = PLAN_MESSAGE_IDS.get(msg_id)
        record = self.board.plan_record(name) if name else None
        if record is None:
            return MAV_RESULT_UNSUPPORTED, []
        return MAV_RESULT_ACCEPTED, [record]

    def mission_request_list(self, req: MissionRequestList) -> list[Record]:
        """MISSION_COUNT of the stored mission (type 0); fence and rally lists are empty."""
        if req.mission_type != 0:
            return [MissionCount(0, GCS_SYSTEM, GCS_COMPONENT, req.mission_type)]
        self._download = self.board.mission_items()
        return [MissionCount(len(self._download), GCS_SYSTEM, GCS_COMPONENT)]

    def mission_request(self, req: MissionRequestInt) -> list[Record]:
        """One item of the mission being downloaded."""
        if req.mission_type != 0 or not 0 <= req.seq < len(self._download):
            return []
        return [self._download[req.seq]]
