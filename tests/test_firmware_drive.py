"""Driving the emulated firmware over a real pty with MANUAL_CONTROL: relays and motion."""

from __future__ import annotations

import math

import pytest

from rov_hil.link.pty_pair import collect, sim_link
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    Attitude,
    Heartbeat,
    LocalPositionNed,
    ScaledPressure2,
    ServoOutputRaw,
    StatusText,
)

SPEED = 5.0  # vehicle seconds per wall second


def vehicle_s(seconds: float) -> float:
    return seconds / SPEED


def of(frames, cls):
    return [f.record for f in frames if isinstance(f.record, cls) and f.src_system == 1]


@pytest.fixture
def vehicle():
    with sim_link(speed=SPEED) as (sim, link):
        yield link


def armed(link):
    ack = link.arm()
    assert ack.result == MAV_RESULT_ACCEPTED
    return link


def test_forward_demand_drives_both_main_relays_to_1900_and_the_vehicle_advances_north(vehicle):
    link = armed(vehicle)
    before = collect(link, vehicle_s(0.5), manual=(0, 0, 500, 0))
    x0 = of(before, LocalPositionNed)[-1].x_m
    frames = collect(link, vehicle_s(3.0), manual=(1000, 0, 500, 0))
    servo = of(frames, ServoOutputRaw)[-1]
    assert servo.servo_us[:3] == (1900, 1900, 1500)
    pos = of(frames, LocalPositionNed)[-1]
    assert pos.x_m - x0 > 0.8  # ~0.78 m/s steady surge at full relay thrust
    assert abs(pos.y_m) < 0.2 * (pos.x_m - x0)
    assert pos.vx_m_s > 0.5


def test_reverse_demand_drives_both_main_relays_to_1100_and_the_vehicle_backs_up(vehicle):
    link = armed(vehicle)
    frames = collect(link, vehicle_s(2.0), manual=(-1000, 0, 500, 0))
    assert of(frames, ServoOutputRaw)[-1].servo_us[:3] == (1100, 1100, 1500)
    assert of(frames, LocalPositionNed)[-1].vx_m_s < -0.3


def test_yaw_demand_runs_the_main_relays_against_each_other_and_turns_the_vehicle_to_starboard(vehicle):
    link = armed(vehicle)
    frames = collect(link, vehicle_s(2.0), manual=(0, 0, 500, 1000))
    assert of(frames, ServoOutputRaw)[-1].servo_us[:3] == (1900, 1100, 1500)
    att = of(frames, Attitude)
    assert att[-1].yawspeed_rad_s > 0.3
    turned = sum(math.remainder(b.yaw_rad - a.yaw_rad, math.tau) for a, b in zip(att, att[1:]))
    assert turned > 1.0  # clockwise seen from above: yaw grows
    frames = collect(link, vehicle_s(1.0), manual=(0, 0, 500, -1000))
    assert of(frames, ServoOutputRaw)[-1].servo_us[:3] == (1100, 1900, 1500)


def test_dive_demand_drives_the_vertical_relay_to_1900_and_the_depth_increases(vehicle):
    link = armed(vehicle)
    d0 = of(collect(link, vehicle_s(0.5), manual=(0, 0, 500, 0)), ScaledPressure2)[-1].depth_m
    frames = collect(link, vehicle_s(3.0), manual=(0, 0, 0, 0))  # z below 500 = down
    assert of(frames, ServoOutputRaw)[-1].servo_us[:3] == (1500, 1500, 1900)
    d1 = of(frames, ScaledPressure2)[-1].depth_m
    assert d1 - d0 > 0.3
    frames = collect(link, vehicle_s(4.0), manual=(0, 0, 1000, 0))  # up
    assert of(frames, ServoOutputRaw)[-1].servo_us[:3] == (1500, 1500, 1100)
    assert of(frames, ScaledPressure2)[-1].depth_m < d1 - 0.3


def test_disarm_stops_every_thruster_at_once_and_further_demands_are_ignored(vehicle):
    link = armed(vehicle)
    collect(link, vehicle_s(1.0), manual=(1000, 0, 0, 0))
    assert link.latest(ServoOutputRaw).servo_us[:3] == (1900, 1900, 1900)
    assert link.disarm().result == MAV_RESULT_ACCEPTED
    frames = collect(link, vehicle_s(1.5), manual=(1000, 0, 0, 1000))
    servos = of(frames, ServoOutputRaw)
    assert servos and all(s.servo_us[:3] == (1500, 1500, 1500) for s in servos[1:])
    assert not of(frames, Heartbeat)[-1].armed
    assert any(t.text.startswith("Disarmed") for t in of(frames, StatusText))


def test_demands_before_arming_leave_the_relays_off(vehicle):
    frames = collect(vehicle, vehicle_s(1.0), manual=(1000, 0, 0, 1000))
    servos = of(frames, ServoOutputRaw)
    assert servos and all(s.servo_us[:3] == (1500, 1500, 1500) for s in servos)


def test_out_of_range_manual_control_is_clamped_not_refused(vehicle):
    link = armed(vehicle)
    collect(link, vehicle_s(0.5), manual=(32767, 0, -32768, 0))
    assert link.latest(ServoOutputRaw).servo_us[:3] == (1900, 1900, 1900)
    collect(link, vehicle_s(0.5), manual=(-32768, 0, 32767, 0))
    assert link.latest(ServoOutputRaw).servo_us[:3] == (1100, 1100, 1100)


def test_every_reported_servo_value_is_a_relay_level_and_changes_are_reported_at_once(vehicle):
    link = armed(vehicle)
    frames = collect(link, vehicle_s(3.0), manual=(400, 0, 300, 150))  # partial demands: relays switch
    servos = of(frames, ServoOutputRaw)
    assert {v for s in servos for v in s.servo_us[:3]} <= {1100, 1500, 1900}
    changes = sum(1 for a, b in zip(servos, servos[1:]) if a.servo_us[:3] != b.servo_us[:3])
    assert changes >= 10
    # A relay change goes out at once, between the 50 Hz reports: some gaps are < 20 ms.
    gaps = [b.time_usec - a.time_usec for a, b in zip(servos, servos[1:])]
    assert min(gaps) < 15000


def time_weighted_duty(servos, channel: int) -> float:
    """Fraction of time channel spends at 1900, from reports on the vehicle clock."""
    on = total = 0.0
    for a, b in zip(servos, servos[1:]):
        dt = b.time_usec - a.time_usec
        total += dt
        if a.servo_us[channel] == 1900:
            on += dt
    return on / total


def test_half_forward_demand_is_time_proportioned_to_half_duty(vehicle):
    link = armed(vehicle)
    collect(link, vehicle_s(0.5), manual=(500, 0, 500, 0))
    servos = of(collect(link, vehicle_s(4.0), manual=(500, 0, 500, 0)), ServoOutputRaw)
    duty = time_weighted_duty(servos, 0)
    assert 0.4 < duty < 0.6
    assert {s.servo_us[0] for s in servos} == {1500, 1900}


def test_threshold_relay_mode_ignores_small_demands_and_holds_large_ones(vehicle):
    link = armed(vehicle)
    assert link.param_set("RELAY_MODE", 1).value == 1.0
    servos = of(collect(link, vehicle_s(1.0), manual=(300, 0, 500, 0)), ServoOutputRaw)
    assert all(s.servo_us[0] == 1500 for s in servos[1:])
    servos = of(collect(link, vehicle_s(1.0), manual=(700, 0, 500, 0)), ServoOutputRaw)
    assert all(s.servo_us[:2] == (1900, 1900) for s in servos[5:])
