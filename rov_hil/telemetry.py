"""Typed records of the ROV link (docs/ROV-LINK.md), independent of pymavlink.

Fields keep the wire's integer units where the wire has them, and say so in their names
(`zacc_mG`, `voltage_battery_mV`), so a record converts to and from a MAVLink message
without loss; properties give SI values. Only rov_hil.link.frame_codec turns these into bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rov_hil.core.depth import (  # noqa: F401 (re-exported: the link's depth rule)
    G_DEPTH_M_S2,
    RHO_DEPTH_KG_M3,
    SEA_LEVEL_HPA,
    depth_from_pressure_m,
    pressure_from_depth_hPa,
)
from rov_hil.core.servo import SERVO_NEUTRAL_US, SERVO_SPAN_US, level_to_servo_us, servo_us_to_level  # noqa: F401 (re-exported)

# ArduSub's mode numbers (ROV-LINK.md)
MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "SURFACE": 9,
    "POSHOLD": 16,
    "MANUAL": 19,
}
MODE_NAMES: dict[int, str] = {v: k for k, v in MODES.items()}

MAV_TYPE_SUBMARINE = 12
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3  # what the vehicle's HEARTBEAT says: ArduSub's conventions (ROV-LINK.md)
MAV_AUTOPILOT_INVALID = 8
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_FAILED = 4
MAV_RESULT_UNSUPPORTED = 3
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6

VEHICLE_SYSTEM, VEHICLE_COMPONENT = 1, 1
GCS_SYSTEM, GCS_COMPONENT = 255, 190


@dataclass(frozen=True)
class Heartbeat:
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.custom_mode, f"MODE{self.custom_mode}")


@dataclass(frozen=True)
class Attitude:
    time_boot_ms: int
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rollspeed_rad_s: float
    pitchspeed_rad_s: float
    yawspeed_rad_s: float


@dataclass(frozen=True)
class ScaledImu:
    time_boot_ms: int
    xacc_mG: int
    yacc_mG: int
    zacc_mG: int
    xgyro_mrad_s: int
    ygyro_mrad_s: int
    zgyro_mrad_s: int
    xmag_mgauss: int
    ymag_mgauss: int
    zmag_mgauss: int


@dataclass(frozen=True)
class ScaledPressure2:
    time_boot_ms: int
    press_abs_hPa: float
    press_diff_hPa: float = 0.0
    temperature_cdegC: int = 2000

    @property
    def depth_m(self) -> float:
        return depth_from_pressure_m(self.press_abs_hPa)


@dataclass(frozen=True)
class LocalPositionNed:
    time_boot_ms: int
    x_m: float
    y_m: float
    z_m: float
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float


@dataclass(frozen=True)
class ServoOutputRaw:
    time_usec: int
    servo_us: tuple[int, ...]  # servo1 port, servo2 starboard, servo3 vertical, ...

    @property
    def levels(self) -> tuple[int, int, int]:
        return tuple(servo_us_to_level(s) for s in self.servo_us[:3])  # type: ignore[return-value]


@dataclass(frozen=True)
class SysStatus:
    voltage_battery_mV: int
    current_battery_cA: int
    errors_comm: int = 0
    drop_rate_comm: int = 0
    # MAV_SYS_STATUS_SENSOR bitmasks: what the vehicle has, uses, and finds healthy.
    sensors_present: int = 0
    sensors_enabled: int = 0
    sensors_health: int = 0

    @property
    def voltage_V(self) -> float:
        return self.voltage_battery_mV / 1000.0


@dataclass(frozen=True)
class VfrHud:
    heading_deg: int
    alt_m: float
    groundspeed_m_s: float = 0.0
    climb_m_s: float = 0.0
    throttle_pct: int = 0
    airspeed_m_s: float = 0.0


@dataclass(frozen=True)
class StatusText:
    severity: int
    text: str


@dataclass(frozen=True)
class ManualControl:
    x: int  # forward, -1000..1000
    y: int  # unused (no sway thruster)
    z: int  # vertical 0..1000, 500 neutral, above 500 = up
    r: int  # yaw, -1000..1000
    buttons: int = 0
    target: int = VEHICLE_SYSTEM


@dataclass(frozen=True)
class CommandLong:
    command: int
    params: tuple[float, float, float, float, float, float, float] = (0.0,) * 7
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT
    confirmation: int = 0


@dataclass(frozen=True)
class CommandAck:
    command: int
    result: int
    target_system: int = 0  # who asked (0: anyone)
    target_component: int = 0


@dataclass(frozen=True)
class ParamValue:
    param_id: str
    value: float
    param_type: int
    param_count: int
    param_index: int


@dataclass(frozen=True)
class ParamSet:
    param_id: str
    value: float
    param_type: int = MAV_PARAM_TYPE_REAL32
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT


@dataclass(frozen=True)
class ParamRequestList:
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT


@dataclass(frozen=True)
class ParamRequestRead:
    param_id: str
    param_index: int = -1
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT


@dataclass(frozen=True)
class HilSensor:
    time_usec: int
    acc_m_s2: tuple[float, float, float]
    gyro_rad_s: tuple[float, float, float]
    mag_gauss: tuple[float, float, float]
    abs_pressure_hPa: float
    temperature_degC: float = 20.0
    fields_updated: int = 0x1FFF


@dataclass(frozen=True)
class SetPositionTargetLocalNed:
    time_boot_ms: int
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    type_mask: int = 0
    coordinate_frame: int = 1  # MAV_FRAME_LOCAL_NED
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT


@dataclass(frozen=True)
class OtherMessage:
    """A valid message of the ardupilotmega dialect (common and ArduPilot's own) that the
    link has no typed record for."""

    name: str
    fields: dict = field(default_factory=dict)


Record = (
    Heartbeat | Attitude | ScaledImu | ScaledPressure2 | LocalPositionNed | ServoOutputRaw | SysStatus
    | VfrHud | StatusText | ManualControl | CommandLong | CommandAck | ParamValue | ParamSet
    | ParamRequestList | ParamRequestRead | HilSensor | SetPositionTargetLocalNed | OtherMessage
)


@dataclass(frozen=True)
class Frame:
    """One decoded message with its envelope (who sent it, sequence number, raw bytes)."""

    record: Record
    src_system: int
    src_component: int
    seq: int
    raw: bytes
    signed: bool = False


# --- the mission protocol (MAVLink's, with local NED items) ------------------------------

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_LOCAL_NED = 1
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID = 5
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15
MAV_MISSION_TYPE_MISSION = 0
MAV_MISSION_TYPE_ALL = 255
# MISSION_ITEM_INT carries local x/y as integers: metres * 1e4 (the MAVLink convention).
LOCAL_XY_SCALE = 1e4


@dataclass(frozen=True)
class MissionCount:
    count: int
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT
    mission_type: int = 0  # MAV_MISSION_TYPE: 0 mission, 1 fence, 2 rally


@dataclass(frozen=True)
class MissionRequestList:
    """A ground station asks for the vehicle's mission (its item count first)."""

    mission_type: int = 0
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT


@dataclass(frozen=True)
class MissionRequestInt:
    seq: int
    target_system: int = GCS_SYSTEM
    target_component: int = GCS_COMPONENT
    mission_type: int = 0


@dataclass(frozen=True)
class MissionItemInt:
    seq: int
    command: int
    x: int
    y: int
    z: float
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    frame: int = MAV_FRAME_LOCAL_NED
    current: int = 0
    autocontinue: int = 1
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT


@dataclass(frozen=True)
class MissionAck:
    result: int
    target_system: int = GCS_SYSTEM
    target_component: int = GCS_COMPONENT
    mission_type: int = 0


@dataclass(frozen=True)
class AutopilotVersion:
    """What the firmware is and can do: MAV_PROTOCOL_CAPABILITY bits, packed versions."""

    capabilities: int
    flight_sw_version: int = 0
    middleware_sw_version: int = 0
    os_sw_version: int = 0
    board_version: int = 0
    vendor_id: int = 0
    product_id: int = 0
    uid: int = 0


@dataclass(frozen=True)
class HomePosition:
    """Where the vehicle started: local NED metres (x north, y east, z down); no GNSS, so
    latitude and longitude stay 0."""

    x_m: float
    y_m: float
    z_m: float
    latitude_e7: int = 0
    longitude_e7: int = 0
    altitude_mm: int = 0
    time_usec: int = 0


@dataclass(frozen=True)
class MissionClearAll:
    mission_type: int = 0
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT


@dataclass(frozen=True)
class Altitude:
    """The vehicle's height in MAVLink's frames [m, up positive]: for a submarine minus its
    depth; relative is to home (HOME_POSITION); terrain NaN and bottom clearance -1 (no
    altimeter)."""

    time_usec: int
    monotonic_m: float
    amsl_m: float
    local_m: float
    relative_m: float
    terrain_m: float = float("nan")
    bottom_clearance_m: float = -1.0


@dataclass(frozen=True)
class FileTransfer:
    """FILE_TRANSFER_PROTOCOL: MAVLink FTP's 251-byte payload (seq, session, opcode, size,
    req_opcode, burst_complete, padding, offset, data)."""

    payload: bytes
    target_system: int = VEHICLE_SYSTEM
    target_component: int = VEHICLE_COMPONENT
    target_network: int = 0


@dataclass(frozen=True)
class MessageInterval:
    """How often the vehicle sends a message: interval_us > 0, or -1 not sent."""

    message_id: int
    interval_us: int


@dataclass(frozen=True)
class MissionCurrent:
    seq: int
    total: int = 0


@dataclass(frozen=True)
class NavControllerOutput:
    """What the guidance is doing: bearing to the target, distance, cross-track error."""

    nav_bearing_deg: int
    target_bearing_deg: int
    wp_dist_m: int
    xtrack_error_m: float
    alt_error_m: float = 0.0
