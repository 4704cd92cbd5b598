"""The emulated firmware, and the compiled firmware on the emulated board, survive garbage and
odd commands, and answer every command."""

from __future__ import annotations

import math
import os
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rov_hil.firmware_sim.board import Board
from rov_hil.link.frame_codec import Codec
from rov_hil.link.pty_pair import collect, sim_link
from rov_hil.model import load_vehicle
from rov_hil.telemetry import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    CommandAck,
    CommandLong,
    Heartbeat,
    HilSensor,
    ManualControl,
    ParamRequestRead,
    ParamSet,
    ServoOutputRaw,
    SetPositionTargetLocalNed,
    StatusText,
    SysStatus,
)

SPEED = 5.0


@pytest.fixture
def link(target):
    with target.link(speed=SPEED) as (sim, link):
        link.vehicle_speed = sim.speed  # the board keeps real time whatever SPEED asks
        yield link
        assert sim.alive, f"firmware died: {sim.last_error()}"


@pytest.fixture
def sim_only_link():
    with sim_link(speed=SPEED) as (sim, link):
        link.vehicle_speed = sim.speed
        yield link
        assert sim.alive, f"firmware died: {sim.last_error()}"


# What each vehicle flies. The board has no position source, so it refuses the modes that
# need one (firmware/INTERFACE.md); firmware_sim's plant knows where it is and flies them all.
CONTRACT_MODES = {"firmware_sim": (("ALT_HOLD", 2), ("STABILIZE", 0), ("POSHOLD", 16), ("SURFACE", 9), ("MANUAL", 19)),
                  "board": (("ALT_HOLD", 2), ("STABILIZE", 0), ("SURFACE", 9), ("MANUAL", 19))}


def test_garbage_and_corrupt_frames_do_not_stop_the_firmware_and_are_counted(link):
    rng = random.Random(7)
    good = Codec(255, 190).encode(ParamRequestRead("FS_GCS_TIMEOUT"))
    junk = [os.urandom(300), good[:7], bytes([0xFD, 200]) + os.urandom(40),
            good[:-2] + b"\x00\x00",  # bad CRC
            bytes([0xFD, 9, 0, 0, 1, 255, 190, 0xFF, 0xFF, 0x0F]) + os.urandom(11)]  # unknown id
    for _ in range(20):
        link.port.write(rng.choice(junk))
    collect(link, 0.3)
    assert link.arm().result == MAV_RESULT_ACCEPTED
    assert link.param_get("FS_GCS_TIMEOUT").value == 5.0
    frames = collect(link, 1.2 / link.vehicle_speed * 1.5)
    sys_status = [f.record for f in frames if isinstance(f.record, SysStatus)]
    assert sys_status and sys_status[-1].errors_comm > 0


def test_an_unsupported_command_is_answered_unsupported_with_a_statustext(link):
    ack = link.command(31000, (1.0,))
    assert ack == CommandAck(31000, MAV_RESULT_UNSUPPORTED, GCS_SYSTEM, GCS_COMPONENT)  # to whoever asked
    texts = [f.record.text for f in collect(link, 0.2) if isinstance(f.record, StatusText)]
    assert "Command 31000 not supported" in texts


def test_every_contract_mode_is_accepted_and_shown_in_the_heartbeat(target, link):
    for name, number in CONTRACT_MODES[target.kind]:
        assert link.set_mode(name).result == MAV_RESULT_ACCEPTED
        collect(link, 1.2 / link.vehicle_speed, until=lambda f, number=number: isinstance(f.record, Heartbeat)
                and f.src_system == 1 and f.record.custom_mode == number)
        assert link.latest(Heartbeat).custom_mode == number


def test_an_unknown_mode_and_a_bad_arm_argument_are_denied(link):
    assert link.command(176, (1.0, 7.0)).result == MAV_RESULT_DENIED
    assert link.command(176, (1.0, math.nan)).result == MAV_RESULT_DENIED
    assert link.command(MAV_CMD_COMPONENT_ARM_DISARM, (0.5,)).result == MAV_RESULT_DENIED
    assert not link.latest(Heartbeat).armed


def test_a_mode_request_that_names_no_mode_of_this_vehicle_is_refused_in_the_same_words(link):
    """The mode rule (ROV-LINK.md, "Who the vehicle says it is") on both firmwares: the PX4
    encoding MAVSDK sends, a base mode without the custom flag and an unknown number are
    refused and change nothing; SET_MODE follows the same rule without an acknowledgement."""
    from pymavlink.dialects.v20 import common as mavlink2

    assert link.set_mode("STABILIZE").result == MAV_RESULT_ACCEPTED
    refusals = (((1.0, 4.0, 3.0), "Mode change refused: sub mode 3.0"),  # MAVSDK's "hold" for a PX4
                ((0.0, 2.0), "Mode change refused: base mode 0.0 not custom"),
                ((1.0, 77.0), "Mode change refused: unknown mode 77.0"))
    for params, words in refusals:
        assert link.command(176, params).result == MAV_RESULT_DENIED, params
        texts = [f.record.text for f in collect(link, 0.3) if isinstance(f.record, StatusText)]
        assert words in texts, (params, texts)
    station = mavlink2.MAVLink(None, srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
    for base, custom, words in ((0, 2, "Mode change refused: base mode 0 not custom"),
                                (1, 77, "Mode change refused: unknown mode 77")):
        link.port.write(station.set_mode_encode(1, base, custom).pack(station))
        texts = [f.record.text for f in collect(link, 0.3) if isinstance(f.record, StatusText)]
        assert words in texts, (base, custom, texts)
    collect(link, 1.2 / link.vehicle_speed)
    assert link.latest(Heartbeat).custom_mode == 0  # STABILIZE throughout
    link.port.write(station.set_mode_encode(1, 1, 2).pack(station))
    collect(link, 1.2 / link.vehicle_speed, until=lambda f: isinstance(f.record, Heartbeat) and f.src_system == 1
            and f.record.custom_mode == 2)
    assert link.latest(Heartbeat).custom_mode == 2  # ALT_HOLD, by SET_MODE with the custom flag


def test_the_board_refuses_the_modes_that_need_a_position_source():
    from rov_hil.simboard import board_link
    from rov_hil.simboard.testing import require_toolchain

    require_toolchain()
    with board_link() as (board, link):
        for name in ("POSHOLD", "GUIDED", "AUTO"):
            assert link.set_mode(name).result == MAV_RESULT_DENIED
        texts = [f.record.text for f in collect(link, 0.3) if isinstance(f.record, StatusText)]
        assert "Mode AUTO refused: no position source" in texts
        assert link.latest(Heartbeat).custom_mode == 19


def test_auto_without_a_mission_drives_nowhere_whatever_the_sticks_say(sim_only_link):
    link = sim_only_link
    assert link.set_mode("AUTO").result == MAV_RESULT_ACCEPTED
    assert link.arm().result == MAV_RESULT_ACCEPTED
    frames = collect(link, 1.0 / link.vehicle_speed, manual=(1000, 0, 0, 0))
    servos = [f.record for f in frames if isinstance(f.record, ServoOutputRaw)]
    assert servos and all(s.servo_us[:2] == (1500, 1500) for s in servos)


def test_commands_addressed_to_another_system_are_ignored(link):
    got = link.wait_for(lambda f: isinstance(f.record, CommandAck), 0.5,
                        before=lambda: link.send(CommandLong(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,) + (0.0,) * 6, 42, 1)))
    assert got is None
    collect(link, 1.2 / link.vehicle_speed)
    assert not link.latest(Heartbeat).armed


# --- the state machine itself, in process: anything at all goes in, nothing comes out broken.

_VEHICLE = load_vehicle()
_floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
_records = st.one_of(
    st.builds(
        ManualControl,
        st.integers(-32768, 32767),
        st.integers(-32768, 32767),
        st.integers(-32768, 32767),
        st.integers(-32768, 32767),
        st.integers(0, 65535),
        st.integers(0, 255),
    ),
    st.builds(
        CommandLong,
        st.sampled_from([400, 176, 11, 512, 0, 65535]),
        st.tuples(*[_floats] * 7),
        st.integers(0, 2),
        st.integers(0, 2),
        st.integers(0, 255),
    ),
    st.builds(ParamSet, st.text("ABCDEFGHIJKLMNOPQRSTUVWXYZ_", max_size=16), _floats),
    st.builds(
        HilSensor,
        st.integers(0, 2**63),
        st.tuples(_floats, _floats, _floats),
        st.tuples(_floats, _floats, _floats),
        st.tuples(_floats, _floats, _floats),
        _floats,
    ),
    st.builds(SetPositionTargetLocalNed, st.integers(0, 2**32 - 1), _floats, _floats, _floats, _floats),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(st.binary(max_size=64), _records), max_size=25), st.booleans())
def test_the_board_survives_any_input_and_keeps_reporting(items, hil_sensors):
    board = Board(_VEHICLE, hil_sensors=hil_sensors)
    gcs = Codec(255, 190)
    for item in items:
        data = item if isinstance(item, bytes) else gcs.encode(item)
        board.receive(data, board.t_s)
        board.step()
        board.telemetry()
        for rec in board.urgent:
            board.codec.encode(rec)  # everything it wants to send is encodable
        board.urgent.clear()
    for _ in range(220):
        board.step()
    urgent, normal = board.telemetry()
    assert board.handler_errors == 0
    assert set(board.relays.levels) <= {-1, 0, 1}
    if not hil_sensors:
        assert all(math.isfinite(c) for c in board.sim.x)
