"""A ground station connecting to the firmware gets an answer to everything it asks.

The sequence is QGroundControl's initial connection (its InitialConnectStateMachine), plus
what MAVProxy asks: AUTOPILOT_VERSION and PROTOCOL_VERSION by MAV_CMD_REQUEST_MESSAGE (512),
component metadata and standard modes (answered, UNSUPPORTED is an answer), every
parameter, the mission list and each of its items, the fence and rally lists, and
HOME_POSITION both ways (REQUEST_MESSAGE 242 and MAV_CMD_GET_HOME_POSITION 410, which
MAVProxy repeats until it has one). SYS_STATUS says what the vehicle has, and nothing that
MAVProxy reads as a fence breach. Then what other clients ask: message intervals (MAVSDK's
set_rate_*), and MAVLink FTP (MAVProxy's and QGroundControl's parameter download for an
ArduPilot vehicle), refused at once.

One test body for every firmware: conftest's `target` runs it on the emulated firmware
(firmware_sim on a pty) and on the compiled board firmware (simboard).
"""

from __future__ import annotations

import pytest

from rov_hil.control.mission import lawnmower
from rov_hil.link.mission_protocol import mission_to_items, upload_mission
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    AutopilotVersion,
    CommandAck,
    CommandLong,
    FileTransfer,
    HomePosition,
    MessageInterval,
    MissionAck,
    MissionCount,
    MissionItemInt,
    MissionRequestInt,
    MissionRequestList,
    ScaledPressure2,
    SysStatus,
)

MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_GET_MESSAGE_INTERVAL, MAV_CMD_SET_MESSAGE_INTERVAL = 510, 511
MSG_HEARTBEAT, MSG_ALTITUDE = 0, 141
MSG_AUTOPILOT_VERSION, MSG_PROTOCOL_VERSION, MSG_HOME_POSITION = 148, 300, 242
MSG_COMPONENT_METADATA, MSG_AVAILABLE_MODES = 397, 435
CAP_PARAM_FLOAT, CAP_MISSION_INT, CAP_SET_POSITION_TARGET_LOCAL_NED, CAP_MAVLINK2 = 2, 4, 128, 8192
CAP_MISSION_FENCE, CAP_MISSION_RALLY = 16384, 32768
S_GEOFENCE = 0x100000
SENSORS = 0x1 | 0x2 | 0x8  # gyro, accelerometer, absolute pressure: what every ROV board has
SPEED = 5.0


@pytest.fixture
def link(target):
    """A connected link to each target of tests/conftest.py (the emulated firmware, the board)."""
    with target.link(speed=SPEED) as (vehicle, link):
        yield link


def command_with_reply(link, command: int, params: tuple, reply_type, timeout_s: float = 2.0):
    """COMMAND_LONG: (its ACK, the message that follows an ACCEPTED one, or None).

    One waiter sees both, so a reply that arrives in the same read as the ACK is not missed."""
    box = {}

    def both(f) -> bool:
        r = f.record
        if f.src_system == 1 and isinstance(r, reply_type):
            box.setdefault("reply", r)
        if isinstance(r, CommandAck) and r.command == command:
            box.setdefault("ack", r)
        return "ack" in box and ("reply" in box or box["ack"].result != MAV_RESULT_ACCEPTED)

    p = tuple(float(v) for v in params) + (0.0,) * (7 - len(params))
    link.wait_for(both, timeout_s, before=lambda: link.send(CommandLong(command, p, 1, 1)))
    assert "ack" in box, f"no COMMAND_ACK for command {command}"
    return box["ack"], box.get("reply")


def request_message(link, msg_id: int, reply_type, timeout_s: float = 2.0):
    return command_with_reply(link, MAV_CMD_REQUEST_MESSAGE, (msg_id,), reply_type, timeout_s)


def mission_download(link, mission_type: int = 0, timeout_s: float = 2.0) -> list[MissionItemInt] | None:
    """The ground station's side of a mission download; None when the vehicle does not answer."""
    frame = link.wait_for(lambda f: isinstance(f.record, MissionCount) and f.src_system == 1, timeout_s,
                          before=lambda: link.send(MissionRequestList(mission_type)))
    if frame is None:
        return None
    assert frame.record.mission_type == mission_type
    items = []
    for seq in range(frame.record.count):
        item = link.wait_for(lambda f, s=seq: isinstance(f.record, MissionItemInt) and f.record.seq == s
                             and f.src_system == 1, timeout_s,
                             before=lambda s=seq: link.send(MissionRequestInt(s, 1, 1, mission_type)))
        assert item is not None, f"no MISSION_ITEM_INT {seq} of {frame.record.count}"
        items.append(item.record)
    link.send(MissionAck(0, 1, 1, mission_type))
    return items


def test_every_request_of_a_connecting_ground_station_is_answered(link):
    # 1. AUTOPILOT_VERSION, with capabilities the firmware really has.
    ack, version = request_message(link, MSG_AUTOPILOT_VERSION, AutopilotVersion)
    assert ack.result == MAV_RESULT_ACCEPTED and version is not None
    caps = version.capabilities
    assert caps & CAP_MAVLINK2 and caps & CAP_PARAM_FLOAT
    assert version.flight_sw_version >> 24 >= 1  # major version

    # 2. PROTOCOL_VERSION, component metadata and standard modes: an answer, not silence
    # (pymavlink's message definitions have no PROTOCOL_VERSION to send: UNSUPPORTED).
    for msg_id in (MSG_PROTOCOL_VERSION, MSG_COMPONENT_METADATA, MSG_AVAILABLE_MODES):
        ack = link.command(MAV_CMD_REQUEST_MESSAGE, (float(msg_id),), timeout_s=2.0)
        assert ack.result in (MAV_RESULT_ACCEPTED, MAV_RESULT_UNSUPPORTED)

    # 4. Every parameter.
    params = link.param_list(timeout_s=10.0)
    assert params and all(p.param_count == len(params) for p in params.values())

    # 5. The mission list (empty so far), then fence and rally where claimed, and asked anyway.
    assert mission_download(link) == []
    for mission_type, cap in ((1, CAP_MISSION_FENCE), (2, CAP_MISSION_RALLY)):
        items = mission_download(link, mission_type)
        assert items is not None, f"no MISSION_COUNT for mission type {mission_type}"
        if not caps & cap:
            assert items == []

    # 6. HOME_POSITION, both ways; MAVProxy's 410 is answered, not refused.
    ack, home = request_message(link, MSG_HOME_POSITION, HomePosition)
    assert ack.result == MAV_RESULT_ACCEPTED and home is not None
    ack, home = command_with_reply(link, MAV_CMD_GET_HOME_POSITION, (), HomePosition)
    assert ack.result == MAV_RESULT_ACCEPTED and home is not None

    # 7. SYS_STATUS: the sensors are present, enabled and healthy; no fence to breach.
    frame = link.wait_for(lambda f: isinstance(f.record, SysStatus), 3.0)
    assert frame is not None
    s = frame.record
    assert s.sensors_present & SENSORS == SENSORS
    assert s.sensors_enabled & SENSORS == SENSORS
    assert s.sensors_health & SENSORS == SENSORS
    assert not s.sensors_present & S_GEOFENCE and s.sensors_health & S_GEOFENCE
    unhealthy = s.sensors_present & s.sensors_enabled & ~s.sensors_health
    assert unhealthy == 0, f"present and enabled but unhealthy: {unhealthy:#x}"


def test_home_is_where_the_vehicle_started(link):
    _, home = command_with_reply(link, MAV_CMD_GET_HOME_POSITION, (), HomePosition)
    depth = link.wait_for(lambda f: isinstance(f.record, ScaledPressure2), 2.0).record.depth_m
    assert abs(home.x_m) < 0.5 and abs(home.y_m) < 0.5
    assert abs(home.z_m - depth) < 0.3  # local NED: z is the depth it started at


def test_a_claimed_mission_capability_is_real_the_uploaded_mission_comes_back(link):
    _, version = request_message(link, MSG_AUTOPILOT_VERSION, AutopilotVersion)
    if not version.capabilities & CAP_MISSION_INT:
        pytest.skip("this firmware does not claim missions")
    mission = lawnmower(lanes=2, lane_length_m=4.0, lane_spacing_m=2.0, depth_m=1.0, speed_m_s=0.4)
    upload_mission(link, mission)
    down = mission_download(link)
    sent = mission_to_items(mission)
    def fields(items):
        return [(i.seq, i.command, i.frame, i.x, i.y) for i in items]

    assert fields(down) == fields(sent)
    # z and the params travel as float32
    assert [v for i in down for v in (i.z, *i.params)] == pytest.approx(
        [v for i in sent for v in (i.z, *i.params)], rel=1e-6
    )


def test_mavlink_ftp_is_refused_at_once(link):
    """MAVProxy and QGroundControl try MAVLink FTP first for the parameters: a NAK at once
    (UnknownCommand, for the request's seq + 1) sends them to PARAM_REQUEST_LIST without
    waiting out their timeout."""
    request = bytes([0x34, 0x12, 0, 4]).ljust(251, b"\0")  # seq 0x1234, OpenFileRO
    frame = link.wait_for(lambda f: isinstance(f.record, FileTransfer) and f.src_system == 1, 1.0,
                          before=lambda: link.send(FileTransfer(request)))
    assert frame is not None, "no answer to an FTP request"
    nak = frame.record.payload
    assert (nak[0], nak[1], nak[3], nak[4], nak[5], nak[12]) == (0x35, 0x12, 129, 1, 4, 7)


def test_message_intervals_are_set_read_and_refused_alike(link):
    """SET_MESSAGE_INTERVAL and GET_MESSAGE_INTERVAL on both firmwares, with the same
    answers: whole milliseconds (20 500 us is kept as 21 ms), -1 stops, 0 restores."""
    def interval(msg_id: int) -> int:
        ack, reply = command_with_reply(link, MAV_CMD_GET_MESSAGE_INTERVAL, (msg_id,), MessageInterval)
        assert ack.result == MAV_RESULT_ACCEPTED and reply is not None and reply.message_id == msg_id
        return reply.interval_us

    def set_interval(msg_id: int, interval_us: float) -> int:
        return link.command(MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), interval_us), timeout_s=2.0).result

    assert interval(MSG_ALTITUDE) == 100_000
    assert set_interval(MSG_ALTITUDE, 20_500.0) == MAV_RESULT_ACCEPTED
    assert interval(MSG_ALTITUDE) == 21_000
    assert set_interval(MSG_ALTITUDE, -1.0) == MAV_RESULT_ACCEPTED
    assert interval(MSG_ALTITUDE) == -1
    assert set_interval(MSG_ALTITUDE, 0.0) == MAV_RESULT_ACCEPTED
    assert interval(MSG_ALTITUDE) == 100_000
    assert set_interval(MSG_ALTITUDE, 10_000.0) == MAV_RESULT_DENIED  # faster than the sensors
    assert set_interval(MSG_ALTITUDE, -2.0) == MAV_RESULT_DENIED
    assert set_interval(MSG_HEARTBEAT, 500_000.0) == MAV_RESULT_DENIED
    assert set_interval(9999, 100_000.0) == MAV_RESULT_UNSUPPORTED
    assert interval(9999) == 0  # a message the vehicle never sends
