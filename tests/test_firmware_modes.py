"""The onboard autopilot in the emulated firmware, driven over a real pty: depth hold,
heading hold, GUIDED go-to, a mission uploaded by the mission protocol and flown in AUTO.
Depth hold and the gains also on the compiled firmware on the emulated board (its depth
sensor fed from the model in the loop)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from rov_hil.control.mission import Mission, Waypoint, lawnmower
from rov_hil.errors import UserError
from rov_hil.link.mission_protocol import mission_to_items, upload_items, upload_mission
from rov_hil.link.pty_pair import collect, sim_link
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    Attitude,
    LocalPositionNed,
    MissionCurrent,
    NavControllerOutput,
    ScaledPressure2,
    SetPositionTargetLocalNed,
)

SPEED = 10.0


def of(frames, cls):
    return [f.record for f in frames if isinstance(f.record, cls) and f.src_system == 1]


@pytest.fixture
def link():
    with sim_link(speed=SPEED) as (sim, link):
        assert link.arm().result == MAV_RESULT_ACCEPTED
        link.vehicle_speed = sim.speed
        yield link


@pytest.fixture
def any_link(target):
    """The emulated firmware or the compiled firmware on the emulated board (in real time),
    for the modes both fly from their own sensors; GUIDED and AUTO need a position source,
    which only firmware_sim has (the board refuses them: test_firmware_robustness)."""
    with target.link(speed=SPEED) as (sim, link):
        assert link.arm().result == MAV_RESULT_ACCEPTED
        link.vehicle_speed = sim.speed
        yield link


def fly(link, vehicle_seconds, manual=(0, 0, 500, 0), until=None):
    """Fly for vehicle_seconds of the vehicle's own clock (ATTITUDE's time_boot_ms): a loaded
    machine runs the emulation slower than asked, and a flight cut short by the wall clock
    would fail for want of time. The wall clock only bounds it (three times the nominal)."""
    start_ms: list[int] = []

    def done(frame) -> bool:
        if until is not None and until(frame):
            return True
        if not isinstance(frame.record, Attitude) or frame.src_system != 1:
            return False
        if not start_ms:
            start_ms.append(frame.record.time_boot_ms)
        return frame.record.time_boot_ms - start_ms[0] >= vehicle_seconds * 1000.0

    return collect(link, 3.0 * vehicle_seconds / link.vehicle_speed, manual=manual, until=done)


def test_alt_hold_keeps_the_depth_the_pilot_leaves_it_at(any_link):
    link = any_link
    assert link.set_mode("ALT_HOLD").result == MAV_RESULT_ACCEPTED
    fly(link, 3.0, manual=(0, 0, 200, 0))  # stick down for 3 s: dive, target follows
    frames = fly(link, 20.0)
    depths = [p.depth_m for p in of(frames, ScaledPressure2)]
    held = depths[len(depths) // 2:]
    assert max(depths) > 1.4  # it really dived from 1 m
    assert max(held) - min(held) < 0.08


def test_stabilize_holds_heading_while_the_pilot_drives_forward(link):
    assert link.set_mode("STABILIZE").result == MAV_RESULT_ACCEPTED
    frames = fly(link, 15.0, manual=(600, 0, 500, 0))
    yaws = [math.degrees(a.yaw_rad) for a in of(frames, Attitude)][100:]
    assert max(abs(y) for y in yaws) < 3.0
    assert of(frames, LocalPositionNed)[-1].x_m > 3.0


def test_guided_goes_to_a_position_target(link):
    assert link.set_mode("GUIDED").result == MAV_RESULT_ACCEPTED
    link.send(SetPositionTargetLocalNed(0, 4.0, 3.0, 1.5, 0.0))
    frames = fly(link, 40.0, manual=None)
    pos = of(frames, LocalPositionNed)[-1]
    assert math.hypot(pos.x_m - 4.0, pos.y_m - 3.0) < 0.5
    assert of(frames, ScaledPressure2)[-1].depth_m == pytest.approx(1.5, abs=0.1)
    assert of(frames, NavControllerOutput)


def test_uploaded_mission_is_flown_in_auto_with_waypoint_and_cross_track_reported(link):
    mission = lawnmower(lanes=2, lane_length_m=5.0, lane_spacing_m=2.0, depth_m=1.2, speed_m_s=0.45)
    assert upload_mission(link, mission) == len(mission_to_items(mission))
    assert link.set_mode("AUTO").result == MAV_RESULT_ACCEPTED
    frames = fly(link, 60.0, manual=None)
    seqs = [m.seq for m in of(frames, MissionCurrent)]
    assert seqs[0] <= 1 and seqs == sorted(seqs) and max(seqs) == len(mission.waypoints) - 1
    xtrack = [n.xtrack_error_m for n in of(frames, NavControllerOutput)]
    assert xtrack and max(abs(x) for x in xtrack) < 0.6
    last = mission.waypoints[-1]
    pos = of(frames, LocalPositionNed)[-1]
    assert math.hypot(pos.x_m - last.north_m, pos.y_m - last.east_m) < 1.0


def test_a_mission_the_vehicle_cannot_fly_is_refused_with_a_reason(link):
    items = mission_to_items(Mission("fast", (Waypoint(0, 0, 1.0), Waypoint(5, 0, 1.0))))
    items[0] = dataclasses.replace(items[0], params=(0.0, 9.0, -1.0, 0.0))  # a 9 m/s speed item
    with pytest.raises(UserError, match=r"refused by the vehicle.*speed 9 m/s out of range"):
        upload_items(link, items)


def test_autopilot_gains_are_parameters(any_link):
    link = any_link
    assert link.param_get("DEPTH_KP").value == pytest.approx(4.0)
    assert link.param_set("DEPTH_KP", 3.0).value == pytest.approx(3.0)
    refused = link.param_set("HDG_KD", float("nan"))
    assert refused.value == pytest.approx(0.3)  # the default stays


def test_the_board_in_stabilize_holds_heading_while_the_pilot_drives_forward():
    # The board has no position source: how far it went is read from the model in the loop.
    from rov_hil.simboard import board_link
    from rov_hil.simboard.testing import require_toolchain

    require_toolchain()
    with board_link() as (board, link):
        assert link.arm().result == MAV_RESULT_ACCEPTED
        assert link.set_mode("STABILIZE").result == MAV_RESULT_ACCEPTED
        x0 = board.model_snapshot().position_ned_m[0]
        frames = collect(link, 15.0, manual=(600, 0, 500, 0))
        yaws = [math.degrees(a.yaw_rad) for a in of(frames, Attitude)][100:]
        # 3.5 deg where firmware_sim holds 3: the model's state reaches the board's sensors
        # from another process, a few milliseconds late on a loaded machine (measured 3.0025).
        assert max(abs(y) for y in yaws) < 3.5
        assert board.model_snapshot().position_ned_m[0] - x0 > 3.0


@pytest.mark.parametrize("late_ticks", [0, 1, 3])
def test_the_onboard_laws_run_on_the_attitude_samples_whatever_tick_the_mode_change_arrives(late_ticks):
    # A command lands on whichever 5 ms tick the link delivers it; the laws must keep their
    # phase to the 50 Hz attitude samples all the same (as `hil sim --manoeuvre` runs them),
    # or each live flight is a different flight.
    from rov_hil.firmware_sim.board import Board
    from rov_hil.link.frame_codec import Codec
    from rov_hil.model import load_vehicle
    from rov_hil.telemetry import MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE, MODES, CommandLong

    board = Board(load_vehicle())
    gcs = Codec(255, 190)
    ap = board.autopilot.autopilot
    ran: list[float] = []
    update = ap.update
    ap.update = lambda mode, nav, pilot: (ran.append(board.t_s), update(mode, nav, pilot))[1]

    def until(t_s: float) -> None:
        while board.t_s < t_s - 1e-9:
            board.step()
            board.telemetry()

    until(0.5 + late_ticks * board.dt_s)
    for cmd, params in ((MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)),
                        (MAV_CMD_DO_SET_MODE, (1.0, float(MODES["STABILIZE"])))):
        board.receive(gcs.encode(CommandLong(cmd, params + (0.0,) * (7 - len(params)), 1, 1)), board.t_s)
    until(1.5)
    assert board.armed and len(ran) >= 49
    # The first run is the mode's entry, at the command's tick; every later one on a sample.
    assert all(abs(t / 0.02 - round(t / 0.02)) < 1e-6 for t in ran[1:]), ran[:6]
