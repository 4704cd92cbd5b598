"""The one module that touches pymavlink and pyserial: encoding, robust framing, .tlog
files, the serial port, the UDP forward and the signing hooks.

Everything else in the project speaks hil.telemetry records. Framing is our own, not
pymavlink's parse_char: after a false start it rescans from the next byte, it never hands
on a frame whose CRC it could not check (unknown message ids), and it counts what it drops.

SerialPort is the one way the project opens a serial device (a real /dev/ttyACM0 or the
slave end of a pty to the emulated firmware): pyserial, exclusive, non-blocking, and every
failure a user can meet turned into a one-line UserError.
"""

from __future__ import annotations

import errno
import hashlib
import hmac
import ipaddress
import os
import select
import socket
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Iterator

import serial
from pymavlink.dialects.v20 import common as mavlink2

from hil.errors import UserError
from hil.telemetry import (
    Attitude,
    CommandAck,
    CommandLong,
    Frame,
    Heartbeat,
    HilSensor,
    LocalPositionNed,
    ManualControl,
    MissionAck,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionRequestInt,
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
        """The pymavlink message object for a record."""
        m = self.mav
        if isinstance(record, Heartbeat):
            return m.heartbeat_encode(record.type, record.autopilot, record.base_mode, record.custom_mode, record.system_status, 3)
        if isinstance(record, Attitude):
            return m.attitude_encode(
                record.time_boot_ms, record.roll_rad, record.pitch_rad, record.yaw_rad,
                record.rollspeed_rad_s, record.pitchspeed_rad_s, record.yawspeed_rad_s,
            )
        if isinstance(record, ScaledImu):
            return m.scaled_imu_encode(
                record.time_boot_ms, record.xacc_mG, record.yacc_mG, record.zacc_mG,
                record.xgyro_mrad_s, record.ygyro_mrad_s, record.zgyro_mrad_s,
                record.xmag_mgauss, record.ymag_mgauss, record.zmag_mgauss,
            )
        if isinstance(record, ScaledPressure2):
            return m.scaled_pressure2_encode(record.time_boot_ms, record.press_abs_hPa, record.press_diff_hPa, record.temperature_cdegC)
        if isinstance(record, LocalPositionNed):
            return m.local_position_ned_encode(
                record.time_boot_ms, record.x_m, record.y_m, record.z_m, record.vx_m_s, record.vy_m_s, record.vz_m_s
            )
        if isinstance(record, ServoOutputRaw):
            servos = list(record.servo_us[:16]) + [0] * (16 - min(len(record.servo_us), 16))
            return m.servo_output_raw_encode(record.time_usec & 0xFFFFFFFF, 0, *servos)
        if isinstance(record, SysStatus):
            return m.sys_status_encode(0, 0, 0, 0, record.voltage_battery_mV, record.current_battery_cA, -1,
                                       record.drop_rate_comm, record.errors_comm, 0, 0, 0, 0)
        if isinstance(record, VfrHud):
            return m.vfr_hud_encode(record.airspeed_m_s, record.groundspeed_m_s, record.heading_deg,
                                    record.throttle_pct, record.alt_m, record.climb_m_s)
        if isinstance(record, StatusText):
            return m.statustext_encode(record.severity, _b(record.text[:50]))
        if isinstance(record, ManualControl):
            return m.manual_control_encode(record.target, record.x, record.y, record.z, record.r, record.buttons)
        if isinstance(record, CommandLong):
            return m.command_long_encode(record.target_system, record.target_component, record.command,
                                         record.confirmation, *record.params)
        if isinstance(record, CommandAck):
            return m.command_ack_encode(record.command, record.result)
        if isinstance(record, ParamValue):
            return m.param_value_encode(_b(record.param_id), record.value, record.param_type,
                                        record.param_count, record.param_index)
        if isinstance(record, ParamSet):
            return m.param_set_encode(record.target_system, record.target_component, _b(record.param_id),
                                      record.value, record.param_type)
        if isinstance(record, ParamRequestList):
            return m.param_request_list_encode(record.target_system, record.target_component)
        if isinstance(record, ParamRequestRead):
            return m.param_request_read_encode(record.target_system, record.target_component,
                                               _b(record.param_id), record.param_index)
        if isinstance(record, HilSensor):
            return m.hil_sensor_encode(record.time_usec, *record.acc_m_s2, *record.gyro_rad_s, *record.mag_gauss,
                                       record.abs_pressure_hPa, 0.0, 0.0, record.temperature_degC, record.fields_updated)
        if isinstance(record, SetPositionTargetLocalNed):
            return m.set_position_target_local_ned_encode(
                record.time_boot_ms, record.target_system, record.target_component, record.coordinate_frame,
                record.type_mask, record.x_m, record.y_m, record.z_m, 0, 0, 0, 0, 0, 0, record.yaw_rad, 0,
            )
        if isinstance(record, MissionCount):
            return m.mission_count_encode(record.target_system, record.target_component, record.count)
        if isinstance(record, MissionRequestInt):
            return m.mission_request_int_encode(record.target_system, record.target_component, record.seq)
        if isinstance(record, MissionItemInt):
            return m.mission_item_int_encode(record.target_system, record.target_component, record.seq, record.frame,
                                             record.command, record.current, record.autocontinue, *record.params,
                                             record.x, record.y, record.z)
        if isinstance(record, MissionAck):
            return m.mission_ack_encode(record.target_system, record.target_component, record.result)
        if isinstance(record, MissionCurrent):
            return m.mission_current_encode(record.seq, record.total)
        if isinstance(record, NavControllerOutput):
            return m.nav_controller_output_encode(0.0, 0.0, record.nav_bearing_deg, record.target_bearing_deg,
                                                  record.wp_dist_m, record.alt_error_m, 0.0, record.xtrack_error_m)
        raise TypeError(f"no MAVLink encoding for {type(record).__name__}")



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


def record_from_message(msg) -> Record:
    """Typed record of a decoded pymavlink message."""
    t = msg.get_type()
    if t == "HEARTBEAT":
        return Heartbeat(msg.type, msg.autopilot, msg.base_mode, msg.custom_mode, msg.system_status)
    if t == "ATTITUDE":
        return Attitude(msg.time_boot_ms, msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if t == "SCALED_IMU":
        return ScaledImu(msg.time_boot_ms, msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro,
                         msg.xmag, msg.ymag, msg.zmag)
    if t == "SCALED_PRESSURE2":
        return ScaledPressure2(msg.time_boot_ms, msg.press_abs, msg.press_diff, msg.temperature)
    if t == "LOCAL_POSITION_NED":
        return LocalPositionNed(msg.time_boot_ms, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
    if t == "SERVO_OUTPUT_RAW":
        return ServoOutputRaw(msg.time_usec, tuple(getattr(msg, f"servo{i}_raw") for i in range(1, 9)))
    if t == "SYS_STATUS":
        return SysStatus(msg.voltage_battery, msg.current_battery, msg.errors_comm, msg.drop_rate_comm)
    if t == "VFR_HUD":
        return VfrHud(msg.heading, msg.alt, msg.groundspeed, msg.climb, msg.throttle, msg.airspeed)
    if t == "STATUSTEXT":
        return StatusText(msg.severity, _s(msg.text))
    if t == "MANUAL_CONTROL":
        return ManualControl(msg.x, msg.y, msg.z, msg.r, msg.buttons, msg.target)
    if t == "COMMAND_LONG":
        return CommandLong(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7),
                           msg.target_system, msg.target_component, msg.confirmation)
    if t == "COMMAND_ACK":
        return CommandAck(msg.command, msg.result)
    if t == "PARAM_VALUE":
        return ParamValue(_s(msg.param_id), msg.param_value, msg.param_type, msg.param_count, msg.param_index)
    if t == "PARAM_SET":
        return ParamSet(_s(msg.param_id), msg.param_value, msg.param_type, msg.target_system, msg.target_component)
    if t == "PARAM_REQUEST_LIST":
        return ParamRequestList(msg.target_system, msg.target_component)
    if t == "PARAM_REQUEST_READ":
        return ParamRequestRead(_s(msg.param_id), msg.param_index, msg.target_system, msg.target_component)
    if t == "HIL_SENSOR":
        return HilSensor(msg.time_usec, (msg.xacc, msg.yacc, msg.zacc), (msg.xgyro, msg.ygyro, msg.zgyro),
                         (msg.xmag, msg.ymag, msg.zmag), msg.abs_pressure, msg.temperature, msg.fields_updated)
    if t == "SET_POSITION_TARGET_LOCAL_NED":
        return SetPositionTargetLocalNed(msg.time_boot_ms, msg.x, msg.y, msg.z, msg.yaw, msg.type_mask,
                                         msg.coordinate_frame, msg.target_system, msg.target_component)
    if t == "MISSION_COUNT":
        return MissionCount(msg.count, msg.target_system, msg.target_component)
    if t == "MISSION_REQUEST_INT":
        return MissionRequestInt(msg.seq, msg.target_system, msg.target_component)
    if t == "MISSION_ITEM_INT":
        return MissionItemInt(msg.seq, msg.command, msg.x, msg.y, msg.z, (msg.param1, msg.param2, msg.param3, msg.param4),
                              msg.frame, msg.current, msg.autocontinue, msg.target_system, msg.target_component)
    if t == "MISSION_ACK":
        return MissionAck(msg.type, msg.target_system, msg.target_component)
    if t == "MISSION_CURRENT":
        return MissionCurrent(msg.seq, msg.total)
    if t == "NAV_CONTROLLER_OUTPUT":
        return NavControllerOutput(msg.nav_bearing, msg.target_bearing, msg.wp_dist, msg.xtrack_error, msg.alt_error)
    return OtherMessage(t, {k: getattr(msg, k) for k in msg.get_fieldnames()})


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


REFUSED = object()  # FrameParser._decode: CRC-valid, but refused by signing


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
            frame = self._decode(bytes(buf[pos : pos + length]))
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
            if length is not None and start + length <= n and self._valid(bytes(buf[start : start + length])):
                return start
            pos = start + 1
        return None

    def _valid(self, raw: bytes) -> bool:
        """CRC check only (a speculative look during resynchronisation): changes no state,
        in particular no signing stream timestamp."""
        msgid = (raw[7] | (raw[8] << 8) | (raw[9] << 16)) if raw[0] == MAGIC_V2 else raw[5]
        if msgid not in mavlink2.mavlink_map:
            return False
        try:
            self.codec.decoder.decode(bytearray(raw))
        except Exception:
            return False
        return True

    def _decode(self, raw: bytes) -> Frame | None:
        msgid = (raw[7] | (raw[8] << 8) | (raw[9] << 16)) if raw[0] == MAGIC_V2 else raw[5]
        if msgid not in mavlink2.mavlink_map:
            self.stats.unknown_ids += 1
            return None
        try:
            msg = self.codec.decoder.decode(bytearray(raw))
        except Exception:  # bad CRC, bad length, or a malformed payload pymavlink cannot unpack
            self.stats.crc_errors += 1
            return None
        if raw[0] == MAGIC_V2:
            seq, sysid, compid = raw[4], raw[5], raw[6]
            signed = bool(raw[2] & _SIGNED_FLAG)
        else:
            seq, sysid, compid = raw[2], raw[3], raw[4]
            signed = False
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


# --- .tlog files -------------------------------------------------------------------------


class TlogWriter:
    """Two-way .tlog: 8-byte big-endian wall-clock microseconds + one raw frame, per record.

    Each record goes to the OS at once (unbuffered file), so a crash or kill -9 loses at most
    the record being written; the reader stops cleanly at a torn last record. write_many()
    hands a batch (the frames of one read) to the OS in one system call: one call per frame
    would make a busy reader give up Python's GIL, and wait to get it back, once per frame.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = open(self.path, "ab", buffering=0)
        self.records = 0

    def write(self, raw: bytes, t_usec: int | None = None) -> None:
        """Append one frame stamped with wall-clock time (now unless given)."""
        if t_usec is None:
            t_usec = time.time_ns() // 1000
        self._file.write(struct.pack(">Q", t_usec) + raw)
        self.records += 1

    def write_many(self, raws, t_usec: int | None = None) -> None:
        """Append frames that arrived together, all stamped t_usec (now unless given)."""
        if not raws:
            return
        if t_usec is None:
            t_usec = time.time_ns() // 1000
        stamp = struct.pack(">Q", t_usec)
        data = b"".join(stamp + raw for raw in raws)
        view = memoryview(data)
        while view:  # an unbuffered file may take less than all (a full disk raises)
            n = self._file.write(view)
            view = view[n:]
        self.records += len(raws)

    def close(self) -> None:
        if not self._file.closed:
            os.fsync(self._file.fileno())
            self._file.close()

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class TlogEntry:
    t_wall_usec: int
    frame: Frame


@dataclass
class TlogDamage:
    """Where and how a .tlog was damaged, for the reader's one-line report."""

    bad_records: int = 0
    first_bad_offset: int | None = None
    truncated_at: int | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def clean(self) -> bool:
        return self.bad_records == 0 and self.truncated_at is None

    def summary(self) -> str:
        if self.clean:
            return "log intact"
        parts = []
        if self.bad_records:
            parts.append(f"{self.bad_records} damaged record(s), first at byte {self.first_bad_offset}")
        if self.truncated_at is not None:
            parts.append(f"truncated at byte {self.truncated_at}")
        return "; ".join(parts)


def read_tlog(path: str | Path, damage: TlogDamage | None = None) -> Iterator[TlogEntry]:
    """Yield every valid record of a .tlog; damaged stretches are skipped and noted in `damage`."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such flight log") from None
    damage = damage if damage is not None else TlogDamage()
    parser_codec = Codec(0, 0)
    stats = ParserStats()
    parser = FrameParser(parser_codec)
    parser.stats = stats
    pos, n = 0, len(data)
    while pos + 8 <= n:
        start = pos + 8
        magic = data[start] if start < n else None
        length = None
        if magic in (MAGIC_V1, MAGIC_V2):
            length = frame_length(data, start)
        if length is not None and start + length <= n:
            frame = parser._decode(data[start : start + length])
            if frame is not None:
                (t_usec,) = struct.unpack(">Q", data[pos:start])
                yield TlogEntry(t_usec, frame)
                pos = start + length
                continue
        if length is not None and start + length > n and magic is not None:
            damage.truncated_at = pos
            return
        # Damaged record: resynchronise on the next position that holds a valid record.
        damage.bad_records += 1
        if damage.first_bad_offset is None:
            damage.first_bad_offset = pos
        pos = _resync(data, pos + 1, parser)
        if pos is None:
            damage.truncated_at = damage.truncated_at or n
            return
    if pos < n:
        damage.truncated_at = pos


def _resync(data: bytes, pos: int, parser: FrameParser) -> int | None:
    """Offset of the next plausible record (timestamp + valid frame) at or after pos."""
    n = len(data)
    while pos + 8 < n:
        nxt = [i for i in (data.find(bytes([MAGIC_V2]), pos + 8), data.find(bytes([MAGIC_V1]), pos + 8)) if i >= 0]
        if not nxt:
            return None
        start = min(nxt)
        length = frame_length(data, start)
        if length is not None and start + length <= n and parser._decode(data[start : start + length]) is not None:
            return start - 8
        pos = start - 8 + 1
    return None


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


# --- serial ports -------------------------------------------------------------------------


class PortLost(UserError):
    """The open port went away (board unplugged, emulated firmware gone): a runtime failure."""


DIALOUT_HINT = "add yourself to the dialout group: sudo usermod -aG dialout $USER, then log in again"


def _available_ports() -> list[str]:
    try:
        from serial.tools import list_ports

        return sorted(p.device for p in list_ports.comports())
    except Exception:  # listing is a courtesy; never let it hide the real error
        return []


def port_error(path: str, exc: BaseException) -> UserError:
    """One-line UserError for a failure to open a serial port."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    low = text.lower()
    if code == errno.ENOENT or "no such file" in low:
        ports = _available_ports()
        hint = f"ports found: {', '.join(ports)}" if ports else "no serial ports found: is the board plugged in?"
        return UserError(f"no such port {path} ({hint})")
    if code in (errno.EACCES, errno.EPERM) or "permission denied" in low:
        return UserError(f"permission denied on {path}: {DIALOUT_HINT}")
    if code in (errno.EBUSY, errno.EAGAIN) or "exclusively lock" in low or "busy" in low:
        return UserError(f"port {path} is busy: another program has it open "
                         "(QGroundControl, MAVProxy, another hil run?); close it and try again")
    if code == errno.ENOTTY or "inappropriate ioctl" in low:
        return UserError(f"{path} is not a serial port")
    if code == errno.EISDIR:
        return UserError(f"{path} is a directory, not a serial port")
    reason = getattr(exc, "strerror", None) or text.split(": ", 1)[-1] or type(exc).__name__
    return UserError(f"cannot open port {path}: {reason}")


class SerialPort:
    """A serial device opened through pyserial: exclusive, non-blocking reads.

    The same class opens a real board (/dev/ttyACM0, /dev/ttyUSB0) and the slave end of the
    pty pair that `hil run --sim` makes for the emulated firmware, so both go through one
    code path. Opening errors are one-line UserErrors; a port that disappears while open
    raises PortLost.
    """

    def __init__(self, path: str, baud: int = 115200, *, exclusive: bool = True) -> None:
        self.path = str(path)
        if not isinstance(baud, int) or baud <= 0:
            raise UserError(f"baud rate must be a positive whole number, got {baud!r}")
        self.baud = baud
        try:
            self._ser = serial.Serial(self.path, baud, timeout=0, write_timeout=2.0, exclusive=exclusive)
        except (serial.SerialException, OSError) as exc:
            raise port_error(self.path, exc) from None
        except ValueError as exc:
            raise UserError(f"cannot open port {self.path} at {baud} baud: {exc}") from None
        self.rx_bytes = 0
        self.tx_bytes = 0

    def fileno(self) -> int:
        return self._ser.fileno()

    @property
    def is_open(self) -> bool:
        return bool(self._ser.is_open)

    def wait_readable(self, timeout_s: float) -> bool:
        """Wait until bytes are available (or timeout_s passes)."""
        if self._ser.in_waiting:
            return True
        try:
            ready, _, _ = select.select([self._ser.fileno()], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return False
        return bool(ready)

    def read(self, max_bytes: int = 4096) -> bytes:
        """Whatever bytes have arrived, without waiting (b"" when none)."""
        try:
            data = self._ser.read(max_bytes)
        except (serial.SerialException, OSError) as exc:
            raise PortLost(f"lost the port {self.path} (unplugged, or the other end closed): {exc}") from None
        self.rx_bytes += len(data)
        return bytes(data)

    def write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
        except serial.SerialTimeoutException:
            raise PortLost(f"writing to {self.path} timed out (flow control, or nothing reading?)") from None
        except (serial.SerialException, OSError) as exc:
            raise PortLost(f"lost the port {self.path} while writing: {exc}") from None
        self.tx_bytes += len(data)

    def write_nowait(self, data: bytes) -> int:
        """Write what the OS accepts now, without waiting; return the count (a UART's view:
        bytes that find no room are lost, as on a line nobody reads)."""
        try:
            n = os.write(self._ser.fileno(), data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno in (errno.EIO, errno.EAGAIN):
                n = 0
            else:
                raise PortLost(f"lost the port {self.path} while writing: {exc}") from None
        self.tx_bytes += n
        return n

    def close(self) -> None:
        try:
            self._ser.close()
        except Exception:
            pass

    def __enter__(self) -> "SerialPort":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- UDP forward ----------------------------------------------------------------------------


def parse_udp_target(text: str) -> tuple[str, int]:
    """HOST:PORT, :PORT or PORT (loopback when the host is left out) -> (host, port)."""
    t = text.strip()
    host, sep, port_s = t.rpartition(":")
    if not sep:
        host, port_s = "", t
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_s)
    except ValueError:
        raise UserError(f"--udp-out wants HOST:PORT (e.g. 127.0.0.1:14550), got {text!r}") from None
    if not 0 < port < 65536:
        raise UserError(f"--udp-out port must be 1..65535, got {port}")
    return host, port


class UdpForward:
    """A UDP peer for QGroundControl or MAVProxy, as MAVProxy's --out: what the vehicle sends
    goes out as one datagram per frame; datagrams that come back (the other ground station's
    commands) are handed to the caller to pass on to the vehicle.

    What comes back can drive the vehicle, so the socket is exposed as little as it can be:
    it is connected to the target (the kernel then delivers datagrams from that address and
    port only), and bound to loopback when the target is on this machine. A target on the
    network is what tells it otherwise: the socket then sits on the one interface that
    routes there, and `warning` says so (callers print it).
    """

    def __init__(self, host: str, port: int) -> None:
        try:
            infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise UserError(f"--udp-out: cannot resolve host {host!r}: {exc.strerror}") from None
        self.address = infos[0][4]
        self.loopback = ipaddress.ip_address(self.address[0]).is_loopback
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.loopback:
                self._sock.bind(("127.0.0.1", 0))
            self._sock.connect(self.address)
        except OSError as exc:
            self._sock.close()
            raise UserError(f"--udp-out: cannot reach {self.address[0]}:{port}: {exc.strerror or exc}") from None
        self._sock.setblocking(False)
        self.local_address = self._sock.getsockname()
        self.sent = 0
        self.received = 0
        self.send_errors = 0

    @property
    def warning(self) -> str | None:
        """One line for the user when the forward is reachable from the network, else None."""
        if self.loopback:
            return None
        host, port = self.address
        return (f"warning: --udp-out {host}:{port} is not on this machine: UDP port {self.local_address[1]} on "
                f"{self.local_address[0]} takes commands for the vehicle from {host}:{port}; "
                "set --signing-key so that no one else can command it")

    def fileno(self) -> int:
        return self._sock.fileno()

    def send(self, raw: bytes) -> None:
        try:
            self._sock.send(raw)
            self.sent += 1
        except OSError:  # nobody listening yet, network down: forwarding is best effort
            self.send_errors += 1

    def receive(self) -> list[bytes]:
        """Datagrams waiting on the socket (never blocks)."""
        out = []
        while True:
            try:
                data = self._sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ECONNREFUSED from an earlier send to a closed port: not fatal.
                self.send_errors += 1
                break
            self.received += 1
            out.append(data)
        return out

    def close(self) -> None:
        self._sock.close()


def mavlink_version() -> str:
    """Version string of the pymavlink in use (for bug reports)."""
    from importlib.metadata import version

    return version("pymavlink")
