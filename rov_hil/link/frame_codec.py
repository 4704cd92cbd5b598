"""The one module that touches pymavlink: the record REGISTRY and Codec, signing, and robust framing.

Everything else in the project speaks rov_hil.telemetry records. Messages are those of the
ardupilotmega dialect: a superset of common (which is all the vehicle sends, ROV-LINK.md),
and what ArduSub, QGroundControl and MAVProxy speak, so frames from their logs and links
decode too. Framing is our own, not pymavlink's parse_char: after a false start it rescans
from the next byte, it never hands on a frame whose CRC it could not check (unknown message
ids), and it counts what it drops.

Why one module for all of it: the guide asks for exactly one place that wraps pymavlink, so
that a change of the library is a change here and nowhere else. Its parts are in this order:
the record REGISTRY and Codec, signing, framing (FrameParser). It owns bytes <-> records and
nothing of where the bytes travel: the serial device is rov_hil.link.serial_port's (the one
place that wraps pyserial), UDP and TCP are rov_hil.link.network's, .tlog files
rov_hil.link.tlog's.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from rov_hil.telemetry import (
    Altitude,
    Attitude,
    AutopilotVersion,
    CommandAck,
    CommandLong,
    FileTransfer,
    Frame,
    Heartbeat,
    HilSensor,
    HomePosition,
    LocalPositionNed,
    ManualControl,
    MessageInterval,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionRequestInt,
    MissionRequestList,
    NavControllerOutput,
    OtherMessage,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    Record,
    ScaledImu,
    ScaledPressure2,
    ServoOutputRaw,
    SetPositionTargetLocalNed,
    StatusText,
    SysStatus,
    VfrHud,
)

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
_SIGNED_FLAG = 0x01
_SIGNATURE_LEN = 13


def _b(text: str) -> bytes:
    return text.encode("ascii", "replace")


def _s(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


class Codec:
    """Encodes records as MAVLink 2 frames from one system/component."""

    def __init__(self, src_system: int, src_component: int) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
        self.mav.robust_parsing = True
        # Decoding goes through a second codec object that never has a key: pymavlink's own
        # signature check updates the stream's timestamp BEFORE it checks the signature (a
        # forged frame with a huge timestamp would lock the real sender out), so signatures
        # are checked here, by Signing, with no state change until one has verified.
        self.decoder = mavlink2.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
        self.decoder.robust_parsing = True
        self.signing: Signing | None = None

    def encode(self, record: Record) -> bytes:
        """The frame bytes for a record (advances this sender's sequence number)."""
        if self.signing is not None and self.mav.signing.sign_outgoing:
            # The signing timestamp follows the wall clock (MAVLink spec), never going back.
            sg = self.mav.signing
            sg.timestamp = max(sg.timestamp, signing_timestamp_now(), self.signing.newest_seen)
        raw = self.message(record).pack(self.mav)
        # pack() stamps the current sequence number but only MAVLink.send() advances it;
        # without this every frame carried seq 0 and receivers could not see loss.
        self.mav.seq = (self.mav.seq + 1) % 256
        return raw

    @property
    def seq(self) -> int:
        """Sequence number the next encoded frame will carry."""
        return self.mav.seq

    def enable_signing(self, key: bytes, *, link_id: int = 0, sign_outgoing: bool = True,
                       allow_unsigned=None, lock_verified_sources: bool = False) -> None:
        """MAVLink 2 signing with a 32-byte key: sign what this codec encodes and check what
        a FrameParser on this codec decodes. allow_unsigned(msg_name) -> bool decides which
        messages are still accepted without a valid signature (None: none): unsigned, wrongly
        signed or replayed. lock_verified_sources: once a (system, component) has sent one
        frame whose signature verified, nothing without a valid signature is accepted from
        it any more (a ground station that must cope with an unsigned vehicle, but must not
        be fooled by a forger once it knows the vehicle signs). The rest count as
        ParserStats.signature_rejects.
        """
        if len(key) != 32:
            raise ValueError("a MAVLink signing key is 32 bytes")
        sg = self.mav.signing
        sg.secret_key = bytes(key)
        sg.link_id = link_id & 0xFF
        sg.sign_outgoing = sign_outgoing
        sg.timestamp = signing_timestamp_now()
        sg.allow_unsigned_callback = None  # pymavlink's decode never sees the key (self.decoder)
        self.signing = Signing(bytes(key), allow_unsigned, lock_verified_sources=lock_verified_sources)

    def message(self, record: Record):
        """The pymavlink message object for a record (through the one REGISTRY)."""
        spec = _BY_CLASS.get(type(record))
        if spec is None:
            raise TypeError(f"no MAVLink encoding for {type(record).__name__}")
        return spec.encode(self.mav, record)



SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01, MAVLink's signing epoch
NEW_STREAM_WINDOW = 60 * 100_000  # a new stream may start up to one minute behind us [10 us]


def signing_timestamp_now() -> int:
    """MAVLink signing timestamp: 10 us units since 2015-01-01."""
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


class Signing:
    """Checks MAVLink 2 signatures on received frames, replay-safe.

    verify() is pure: it says whether a frame's signature is good and its timestamp newer
    than the last accepted one of its stream (link_id, system, component), and changes
    nothing. accept() then records the timestamp, and is called only for frames whose
    signature verified and which are handed on. A forged frame (any timestamp) or a
    speculative decode during resynchronisation therefore never moves a stream's clock.
    """

    GOOD, UNSIGNED, BAD_SIGNATURE, REPLAYED = "good", "unsigned", "bad signature", "replayed"

    def __init__(self, key: bytes, allow_unsigned=None, *, lock_verified_sources: bool = False) -> None:
        self.key = key
        self.allow_unsigned = allow_unsigned
        self.lock_verified_sources = lock_verified_sources
        self.stream_timestamps: dict[tuple[int, int, int], int] = {}
        self.verified_sources: set[tuple[int, int]] = set()
        self.newest_seen = 0  # newest timestamp of a verified frame

    def allows(self, name: str, source: tuple[int, int]) -> bool:
        """Whether a frame without a valid signature is still accepted."""
        if self.lock_verified_sources and source in self.verified_sources:
            return False
        return self.allow_unsigned is not None and bool(self.allow_unsigned(name))

    def verify(self, raw: bytes) -> str:
        """GOOD, UNSIGNED, BAD_SIGNATURE or REPLAYED for a CRC-valid frame; no state change."""
        if raw[0] != MAGIC_V2 or not raw[2] & _SIGNED_FLAG or len(raw) < 10 + _SIGNATURE_LEN + 2:
            return self.UNSIGNED
        digest = hashlib.sha256(self.key + raw[:-6]).digest()[:6]
        if not hmac.compare_digest(digest, raw[-6:]):
            return self.BAD_SIGNATURE
        stamp = int.from_bytes(raw[-12:-6], "little")
        last = self.stream_timestamps.get((raw[-13], raw[5], raw[6]))
        if last is not None:
            if stamp <= last:
                return self.REPLAYED
        elif stamp + NEW_STREAM_WINDOW < max(signing_timestamp_now(), self.newest_seen):
            return self.REPLAYED  # a "new" stream from more than a minute ago: an old capture
        return self.GOOD

    def accept(self, raw: bytes) -> None:
        """Record the timestamp of a frame that verified GOOD (call only then)."""
        stamp = int.from_bytes(raw[-12:-6], "little")
        self.stream_timestamps[(raw[-13], raw[5], raw[6])] = stamp
        self.verified_sources.add((raw[5], raw[6]))
        if stamp > self.newest_seen:
            self.newest_seen = stamp


@dataclass(frozen=True)
class RecordSpec:
    """One row of the registry: a record class, its MAVLink name, and the two directions."""

    cls: type
    name: str
    encode: Callable  # (pymavlink MAVLink, record) -> pymavlink message
    decode: Callable  # pymavlink message -> record


def _servos16(servo_us) -> list[int]:
    return list(servo_us[:16]) + [0] * (16 - min(len(servo_us), 16))


# The ONE table of record class <-> MAVLink name <-> encode <-> decode. Codec.message,
# record_from_message and message_name all read it, so a record added here is known to the
# codec, the parser, the link's rate figures and the .tlog reader at once.
REGISTRY: tuple[RecordSpec, ...] = (
    RecordSpec(Heartbeat, "HEARTBEAT",
               lambda m, r: m.heartbeat_encode(r.type, r.autopilot, r.base_mode, r.custom_mode, r.system_status, 3),
               lambda g: Heartbeat(g.type, g.autopilot, g.base_mode, g.custom_mode, g.system_status)),
    RecordSpec(Attitude, "ATTITUDE",
               lambda m, r: m.attitude_encode(r.time_boot_ms, r.roll_rad, r.pitch_rad, r.yaw_rad,
                                              r.rollspeed_rad_s, r.pitchspeed_rad_s, r.yawspeed_rad_s),
               lambda g: Attitude(g.time_boot_ms, g.roll, g.pitch, g.yaw, g.rollspeed, g.pitchspeed, g.yawspeed)),
    RecordSpec(ScaledImu, "SCALED_IMU",
               lambda m, r: m.scaled_imu_encode(r.time_boot_ms, r.xacc_mG, r.yacc_mG, r.zacc_mG, r.xgyro_mrad_s,
                                                r.ygyro_mrad_s, r.zgyro_mrad_s, r.xmag_mgauss, r.ymag_mgauss,
                                                r.zmag_mgauss),
               lambda g: ScaledImu(g.time_boot_ms, g.xacc, g.yacc, g.zacc, g.xgyro, g.ygyro, g.zgyro,
                                   g.xmag, g.ymag, g.zmag)),
    RecordSpec(ScaledPressure2, "SCALED_PRESSURE2",
               lambda m, r: m.scaled_pressure2_encode(r.time_boot_ms, r.press_abs_hPa, r.press_diff_hPa,
                                                      r.temperature_cdegC),
               lambda g: ScaledPressure2(g.time_boot_ms, g.press_abs, g.press_diff, g.temperature)),
    RecordSpec(LocalPositionNed, "LOCAL_POSITION_NED",
               lambda m, r: m.local_position_ned_encode(r.time_boot_ms, r.x_m, r.y_m, r.z_m, r.vx_m_s, r.vy_m_s,
                                                        r.vz_m_s),
               lambda g: LocalPositionNed(g.time_boot_ms, g.x, g.y, g.z, g.vx, g.vy, g.vz)),
    RecordSpec(ServoOutputRaw, "SERVO_OUTPUT_RAW",
               lambda m, r: m.servo_output_raw_encode(r.time_usec & 0xFFFFFFFF, 0, *_servos16(r.servo_us)),
               lambda g: ServoOutputRaw(g.time_usec, tuple(getattr(g, f"servo{i}_raw") for i in range(1, 17)))),
    RecordSpec(SysStatus, "SYS_STATUS",
               lambda m, r: m.sys_status_encode(r.sensors_present, r.sensors_enabled, r.sensors_health, 0,
                                                r.voltage_battery_mV, r.current_battery_cA, -1,
                                                r.drop_rate_comm, r.errors_comm, 0, 0, 0, 0),
               lambda g: SysStatus(g.voltage_battery, g.current_battery, g.errors_comm, g.drop_rate_comm,
                                   g.onboard_control_sensors_present, g.onboard_control_sensors_enabled,
                                   g.onboard_control_sensors_health)),
    RecordSpec(VfrHud, "VFR_HUD",
               lambda m, r: m.vfr_hud_encode(r.airspeed_m_s, r.groundspeed_m_s, r.heading_deg, r.throttle_pct,
                                             r.alt_m, r.climb_m_s),
               lambda g: VfrHud(g.heading, g.alt, g.groundspeed, g.climb, g.throttle, g.airspeed)),
    RecordSpec(StatusText, "STATUSTEXT",
               lambda m, r: m.statustext_encode(r.severity, _b(r.text[:50])),
               lambda g: StatusText(g.severity, _s(g.text))),
    RecordSpec(ManualControl, "MANUAL_CONTROL",
               lambda m, r: m.manual_control_encode(r.target, r.x, r.y, r.z, r.r, r.buttons),
               lambda g: ManualControl(g.x, g.y, g.z, g.r, g.buttons, g.target)),
    RecordSpec(CommandLong, "COMMAND_LONG",
               lambda m, r: m.command_long_encode(r.target_system, r.target_component, r.command, r.confirmation,
                                                  *r.params),
               lambda g: CommandLong(g.command, (g.param1, g.param2, g.param3, g.param4, g.param5, g.param6, g.param7),
                                     g.target_system, g.target_component, g.confirmation)),
    RecordSpec(CommandAck, "COMMAND_ACK",
               lambda m, r: m.command_ack_encode(r.command, r.result, 0, 0, r.target_system, r.target_component),
               lambda g: CommandAck(g.command, g.result, g.target_system, g.target_component)),
    RecordSpec(ParamValue, "PARAM_VALUE",
               lambda m, r: m.param_value_encode(_b(r.param_id), r.value, r.param_type, r.param_count, r.param_index),
               lambda g: ParamValue(_s(g.param_id), g.param_value, g.param_type, g.param_count, g.param_index)),
    RecordSpec(ParamSet, "PARAM_SET",
               lambda m, r: m.param_set_encode(r.target_system, r.target_component, _b(r.param_id), r.value,
                                               r.param_type),
               lambda g: ParamSet(_s(g.param_id), g.param_value, g.param_type, g.target_system, g.target_component)),
    RecordSpec(ParamRequestList, "PARAM_REQUEST_LIST",
               lambda m, r: m.param_request_list_encode(r.target_system, r.target_component),
               lambda g: ParamRequestList(g.target_system, g.target_component)),
    RecordSpec(ParamRequestRead, "PARAM_REQUEST_READ",
               lambda m, r: m.param_request_read_encode(r.target_system, r.target_component, _b(r.param_id),
                                                        r.param_index),
               lambda g: ParamRequestRead(_s(g.param_id), g.param_index, g.target_system, g.target_component)),
    RecordSpec(HilSensor, "HIL_SENSOR",
               lambda m, r: m.hil_sensor_encode(r.time_usec, *r.acc_m_s2, *r.gyro_rad_s, *r.mag_gauss,
                                                r.abs_pressure_hPa, 0.0, 0.0, r.temperature_degC, r.fields_updated),
               lambda g: HilSensor(g.time_usec, (g.xacc, g.yacc, g.zacc), (g.xgyro, g.ygyro, g.zgyro),
                                   (g.xmag, g.ymag, g.zmag), g.abs_pressure, g.temperature, g.fields_updated)),
    RecordSpec(SetPositionTargetLocalNed, "SET_POSITION_TARGET_LOCAL_NED",
               lambda m, r: m.set_position_target_local_ned_encode(
                   r.time_boot_ms, r.target_system, r.target_component, r.coordinate_frame, r.type_mask,
                   r.x_m, r.y_m, r.z_m, 0, 0, 0, 0, 0, 0, r.yaw_rad, 0),
               lambda g: SetPositionTargetLocalNed(g.time_boot_ms, g.x, g.y, g.z, g.yaw, g.type_mask,
                                                   g.coordinate_frame, g.target_system, g.target_component)),
    RecordSpec(MissionCount, "MISSION_COUNT",
               lambda m, r: m.mission_count_encode(r.target_system, r.target_component, r.count, r.mission_type),
               lambda g: MissionCount(g.count, g.target_system, g.target_component, g.mission_type)),
    RecordSpec(MissionRequestList, "MISSION_REQUEST_LIST",
               lambda m, r: m.mission_request_list_encode(r.target_system, r.target_component, r.mission_type),
               lambda g: MissionRequestList(g.mission_type, g.target_system, g.target_component)),
    RecordSpec(MissionRequestInt, "MISSION_REQUEST_INT",
               lambda m, r: m.mission_request_int_encode(r.target_system, r.target_component, r.seq, r.mission_type),
               lambda g: MissionRequestInt(g.seq, g.target_system, g.target_component, g.mission_type)),
    RecordSpec(MissionItemInt, "MISSION_ITEM_INT",
               lambda m, r: m.mission_item_int_encode(r.target_system, r.target_component, r.seq, r.frame, r.command,
                                                      r.current, r.autocontinue, *r.params, r.x, r.y, r.z),
               lambda g: MissionItemInt(g.seq, g.command, g.x, g.y, g.z, (g.param1, g.param2, g.param3, g.param4),
                                        g.frame, g.current, g.autocontinue, g.target_system, g.target_component)),
    RecordSpec(MissionAck, "MISSION_ACK",
               lambda m, r: m.mission_ack_encode(r.target_system, r.target_component, r.result, r.mission_type),
               lambda g: MissionAck(g.type, g.target_system, g.target_component, g.mission_type)),
    RecordSpec(AutopilotVersion, "AUTOPILOT_VERSION",
               lambda m, r: m.autopilot_version_encode(r.capabilities, r.flight_sw_version, r.middleware_sw_version,
                                                       r.os_sw_version, r.board_version, [0] * 8, [0] * 8, [0] * 8,
                                                       r.vendor_id, r.product_id, r.uid),
               lambda g: AutopilotVersion(g.capabilities, g.flight_sw_version, g.middleware_sw_version,
                                          g.os_sw_version, g.board_version, g.vendor_id, g.product_id, g.uid)),
    RecordSpec(HomePosition, "HOME_POSITION",
               lambda m, r: m.home_position_encode(r.latitude_e7, r.longitude_e7, r.altitude_mm, r.x_m, r.y_m, r.z_m,
                                                   [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, r.time_usec),
               lambda g: HomePosition(g.x, g.y, g.z, g.latitude, g.longitude, g.altitude, g.time_usec)),
    RecordSpec(MissionClearAll, "MISSION_CLEAR_ALL",
               lambda m, r: m.mission_clear_all_encode(r.target_system, r.target_component, r.mission_type),
               lambda g: MissionClearAll(g.mission_type, g.target_system, g.target_component)),
    RecordSpec(Altitude, "ALTITUDE",
               lambda m, r: m.altitude_encode(r.time_usec, r.monotonic_m, r.amsl_m, r.local_m, r.relative_m,
                                              r.terrain_m, r.bottom_clearance_m),
               lambda g: Altitude(g.time_usec, g.altitude_monotonic, g.altitude_amsl, g.altitude_local,
                                  g.altitude_relative, g.altitude_terrain, g.bottom_clearance)),
    RecordSpec(FileTransfer, "FILE_TRANSFER_PROTOCOL",
               lambda m, r: m.file_transfer_protocol_encode(r.target_network, r.target_system, r.target_component,
                                                            list(r.payload)),
               lambda g: FileTransfer(bytes(g.payload), g.target_system, g.target_component, g.target_network)),
    RecordSpec(MessageInterval, "MESSAGE_INTERVAL",
               lambda m, r: m.message_interval_encode(r.message_id, r.interval_us),
               lambda g: MessageInterval(g.message_id, g.interval_us)),
    RecordSpec(MissionCurrent, "MISSION_CURRENT",
               lambda m, r: m.mission_current_encode(r.seq, r.total),
               lambda g: MissionCurrent(g.seq, g.total)),
    RecordSpec(NavControllerOutput, "NAV_CONTROLLER_OUTPUT",
               lambda m, r: m.nav_controller_output_encode(0.0, 0.0, r.nav_bearing_deg, r.target_bearing_deg,
                                                           r.wp_dist_m, r.alt_error_m, 0.0, r.xtrack_error_m),
               lambda g: NavControllerOutput(g.nav_bearing, g.target_bearing, g.wp_dist, g.xtrack_error, g.alt_error)),
)
_BY_CLASS: dict[type, RecordSpec] = {s.cls: s for s in REGISTRY}
_BY_NAME: dict[str, RecordSpec] = {s.name: s for s in REGISTRY}


def record_from_message(msg) -> Record:
    """Typed record of a decoded pymavlink message (OtherMessage for one not in the registry)."""
    t = msg.get_type()
    spec = _BY_NAME.get(t)
    if spec is not None:
        return spec.decode(msg)
    return OtherMessage(t, {k: getattr(msg, k) for k in msg.get_fieldnames()})


def message_name(record: Record) -> str:
    """MAVLink name of a record (HEARTBEAT, ATTITUDE, ...; an OtherMessage keeps its own)."""
    if isinstance(record, OtherMessage):
        return record.name
    spec = _BY_CLASS.get(type(record))
    return spec.name if spec is not None else type(record).__name__.upper()


class FrameHeader(NamedTuple):
    """Who sent a frame and what it is, from its header alone (no CRC check)."""

    msgid: int
    seq: int
    src_system: int
    src_component: int


def frame_header(raw: bytes) -> FrameHeader:
    """The header fields of a complete MAVLink 1 or 2 frame."""
    if raw[0] == MAGIC_V2:
        return FrameHeader(raw[7] | (raw[8] << 8) | (raw[9] << 16), raw[4], raw[5], raw[6])
    return FrameHeader(raw[5], raw[2], raw[3], raw[4])


def message_name_of(msgid: int) -> str | None:
    """The dialect's name of a message id (None when the dialect does not know it)."""
    cls = mavlink2.mavlink_map.get(msgid)
    return cls.msgname if cls is not None else None


def enum_name(enum: str, value: int) -> str | None:
    """The dialect's name of an enum value, e.g. ("MAV_TYPE", 12) -> "MAV_TYPE_SUBMARINE"."""
    entry = mavlink2.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else None


def frame_length(buf: bytes | bytearray | memoryview, start: int = 0) -> int | None:
    """Total length of the frame starting at buf[start] (from its header), None if unknown yet."""
    avail = len(buf) - start
    if avail < 2:
        return None
    magic = buf[start]
    if magic == MAGIC_V2:
        if avail < 3:
            return None
        sig = _SIGNATURE_LEN if buf[start + 2] & _SIGNED_FLAG else 0
        return 10 + buf[start + 1] + 2 + sig
    if magic == MAGIC_V1:
        return 6 + buf[start + 1] + 2
    raise ValueError("not at a frame start")


@dataclass
class ParserStats:
    """What the parser dropped, by cause (for the link-health display)."""

    frames: int = 0
    bad_bytes: int = 0
    crc_errors: int = 0
    unknown_ids: int = 0
    signature_rejects: int = 0  # with signing: frames refused (the three causes below)
    unsigned_rejects: int = 0
    bad_signature_rejects: int = 0
    replay_rejects: int = 0
    last_reject: str = ""  # e.g. "unsigned COMMAND_LONG from 255/190"
    rejects_by_kind: dict[str, int] = field(default_factory=dict)  # "unsigned COMMAND_LONG" -> count


REFUSED = object()  # FrameParser.decode_frame: CRC-valid, but refused by signing


class FrameParser:
    """Turns a byte stream into Frames; garbage is counted, never passed on."""

    def __init__(self, codec: Codec | None = None) -> None:
        self.codec = codec or Codec(0, 0)
        self._buf = bytearray()
        self.stats = ParserStats()

    def reset(self) -> None:
        """Forget a partial frame (the line was cut: its rest will never come)."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[Frame]:
        """Append bytes and return every complete valid frame now available."""
        buf = self._buf
        buf += data
        out: list[Frame] = []
        pos = 0
        n = len(buf)
        while pos < n:
            v2 = buf.find(MAGIC_V2, pos)
            v1 = buf.find(MAGIC_V1, pos)
            starts = [s for s in (v1, v2) if s >= 0]
            if not starts:
                self.stats.bad_bytes += n - pos
                pos = n
                break
            start = min(starts)
            self.stats.bad_bytes += start - pos
            pos = start
            length = frame_length(buf, pos)
            if length is None or pos + length > n:
                # Incomplete: a real frame still arriving, or a false start whose bogus length
                # would swallow the frames behind it. A complete CRC-valid frame further on
                # settles it (CRC makes a fake one inside a real payload vanishingly rare).
                later = self._next_valid_start(buf, pos + 1, n)
                if later is None:
                    break  # wait for more bytes
                self.stats.bad_bytes += later - pos
                pos = later
                continue
            frame = self.decode_frame(bytes(buf[pos : pos + length]))
            if frame is REFUSED:  # a well-formed frame that signing refused: skip it whole
                pos += length
                continue
            if frame is None:
                # A false start: the real frame may begin inside it, so rescan from the next byte.
                self.stats.bad_bytes += 1
                pos += 1
                continue
            out.append(frame)
            pos += length
        del buf[:pos]
        # A header claiming a long frame that never completes must not stall the stream.
        if len(buf) > 4096:
            self.stats.bad_bytes += 1
            del buf[:1]
            out.extend(self.feed(b""))
        return out

    def _next_valid_start(self, buf: bytearray, pos: int, n: int) -> int | None:
        """Offset of the first complete, valid frame at or after pos, or None."""
        while pos < n:
            starts = [s for s in (buf.find(MAGIC_V2, pos), buf.find(MAGIC_V1, pos)) if s >= 0]
            if not starts:
                return None
            start = min(starts)
            length = frame_length(buf, start)
            if length is not None and start + length <= n and self.is_valid(bytes(buf[start : start + length])):
                return start
            pos = start + 1
        return None

    def is_valid(self, raw: bytes) -> bool:
        """CRC check only (a speculative look during resynchronisation): changes no state,
        in particular no signing stream timestamp."""
        if frame_header(raw).msgid not in mavlink2.mavlink_map:
            return False
        try:
            self.codec.decoder.decode(bytearray(raw))
        except Exception:
            return False
        return True

    def decode_frame(self, raw: bytes) -> Frame | None:
        """The Frame of one complete frame's bytes; None (counted in stats) when its message
        id is unknown or its CRC fails; REFUSED when signing refuses it."""
        head = frame_header(raw)
        if head.msgid not in mavlink2.mavlink_map:
            self.stats.unknown_ids += 1
            return None
        try:
            msg = self.codec.decoder.decode(bytearray(raw))
        except Exception:  # bad CRC, bad length, or a malformed payload pymavlink cannot unpack
            self.stats.crc_errors += 1
            return None
        msgid, seq, sysid, compid = head
        signed = raw[0] == MAGIC_V2 and bool(raw[2] & _SIGNED_FLAG)
        signing = self.codec.signing
        if signing is not None:
            verdict = signing.verify(raw)
            if verdict == Signing.GOOD:
                signing.accept(raw)
            else:
                signed = False  # not a verified signature: treated as unsigned
                name = mavlink2.mavlink_map[msgid].msgname
                if not signing.allows(name, (sysid, compid)):
                    self._reject(verdict, name, sysid, compid)
                    return REFUSED  # type: ignore[return-value]
        self.stats.frames += 1
        return Frame(record_from_message(msg), sysid, compid, seq, raw, signed)

    def _reject(self, verdict: str, name: str, sysid: int, compid: int) -> None:
        st = self.stats
        st.signature_rejects += 1
        if verdict == Signing.UNSIGNED:
            st.unsigned_rejects += 1
        elif verdict == Signing.BAD_SIGNATURE:
            st.bad_signature_rejects += 1
        else:
            st.replay_rejects += 1
        st.last_reject = f"{verdict} {name} from {sysid}/{compid}"
        kind = f"{verdict} {name}"
        st.rejects_by_kind[kind] = st.rejects_by_kind.get(kind, 0) + 1


def signing_key_from_text(text: str) -> bytes:
    """A 32-byte signing key from 64 hex digits, or the SHA-256 of a passphrase (as MAVProxy)."""
    import hashlib

    t = text.strip()
    if len(t) == 64:
        try:
            return bytes.fromhex(t)
        except ValueError:
            pass
    return hashlib.sha256(t.encode("utf-8")).digest()


def mavlink_version() -> str:
    """Version string of the pymavlink in use (for bug reports)."""
    from importlib.metadata import version

    return version("pymavlink")
