"""Hardware in the loop: the board (emulated, plant off, reading HIL_SENSOR) and the bridge's
model on this side close the loop through the relays."""

from __future__ import annotations

import math
import time

import pytest

from rov_hil.link.pty_pair import collect, sim_link
from rov_hil.model import load_vehicle
from rov_hil.sim.hil_bridge import HilBridge
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    Attitude,
    LocalPositionNed,
    ScaledPressure2,
    ServoOutputRaw,
    StatusText,
)

SPEED = 4.0


def fly(link, bridge, wall_s, manual):
    frames = []
    end = time.monotonic() + wall_s
    next_manual = 0.0
    while time.monotonic() < end:
        if time.monotonic() >= next_manual:
            link.manual_control(*manual)
            next_manual = time.monotonic() + 0.05
        got = link.poll(0.004)
        bridge.update(got)
        frames += got
    return frames


def of(frames, cls):
    return [f.record for f in frames if isinstance(f.record, cls) and f.src_system == 1]


@pytest.fixture
def hil():
    with sim_link(speed=SPEED, hil_sensors=True) as (sim, link):
        yield link, HilBridge(link, load_vehicle(), speed=SPEED)


def test_a_hil_board_refuses_to_arm_without_hil_sensor_data(hil):
    link, _bridge = hil
    assert link.arm().result == MAV_RESULT_DENIED
    texts = [f.record.text for f in collect(link, 0.2) if isinstance(f.record, StatusText)]
    assert any(t.startswith("Arm refused: no HIL_SENSOR") for t in texts)


def test_hil_closes_the_loop_relays_drive_the_model_and_the_board_reports_the_models_motion(hil):
    link, bridge = hil
    frames = fly(link, bridge, 1.0 / SPEED, (0, 0, 500, 0))
    # Sensors only from HIL_SENSOR: depth is the model's 1 m; no positioning on real hardware.
    assert of(frames, ScaledPressure2)[-1].depth_m == pytest.approx(1.0, abs=0.05)
    assert not of(frames, LocalPositionNed)
    assert link.arm().result == MAV_RESULT_ACCEPTED

    # Yaw: the board's relays turn the model; the board's attitude, computed from the model's
    # gyro and magnetometer samples, follows the model's heading.
    frames = fly(link, bridge, 2.0 / SPEED, (0, 0, 500, 1000))
    assert of(frames, ServoOutputRaw)[-1].servo_us[:3] == (1900, 1100, 1500)
    assert bridge.levels == (1, -1, 0)
    model_yaw = bridge.snapshot().euler_rad[2]
    board = of(frames, Attitude)
    assert board[-1].yawspeed_rad_s > 0.3
    assert abs(math.remainder(board[-1].yaw_rad - model_yaw, math.tau)) < 0.35

    # Dive: the model sinks, the board's depth sensor (HIL_SENSOR pressure) sees it.
    frames = fly(link, bridge, 3.0 / SPEED, (0, 0, 0, 0))
    assert of(frames, ServoOutputRaw)[-1].servo_us[:3] == (1500, 1500, 1900)
    model_depth = bridge.snapshot().position_ned_m[2]
    assert model_depth > 1.3
    assert of(frames, ScaledPressure2)[-1].depth_m == pytest.approx(model_depth, abs=0.1)

    # Disarm: the board's relays go off and so do the model's thrusters.
    assert link.disarm().result == MAV_RESULT_ACCEPTED
    fly(link, bridge, 0.5 / SPEED, (1000, 0, 500, 0))
    assert bridge.levels == (0, 0, 0)
    assert bridge.sensor_messages > 100
