"""The console's VehicleState: what the pilot sees, from telemetry records alone."""

import math

from rov_hil.console.state import VehicleState
from rov_hil.link.records import LinkHealth
from rov_hil.telemetry import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    MODES,
    Attitude,
    Heartbeat,
    LocalPositionNed,
    ManualControl,
    ScaledPressure2,
    ServoOutputRaw,
    StatusText,
    SysStatus,
    pressure_from_depth_hPa,
)


def hb(mode="MANUAL", armed=False, status=MAV_STATE_STANDBY):
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return Heartbeat(12, 0, base, MODES[mode], status)


def test_depth_rate_comes_from_successive_pressure_samples():
    s = VehicleState()
    for i in range(11):  # 10 Hz, descending at 0.2 m/s
        s.update(ScaledPressure2(1000 + 100 * i, pressure_from_depth_hPa(1.0 + 0.02 * i)))
    snap = s.snapshot()
    assert math.isclose(snap.depth_m, 1.2, abs_tol=1e-6)
    assert math.isclose(snap.depth_rate_m_s, 0.2, rel_tol=1e-3)


def test_depth_target_is_the_depth_where_depth_hold_engaged_and_follows_the_stick():
    s = VehicleState()
    s.update(hb("MANUAL"))
    s.update(ScaledPressure2(0, pressure_from_depth_hPa(1.5)))
    assert s.snapshot().depth_target_m is None
    s.update(hb("ALT_HOLD"))
    assert math.isclose(s.snapshot().depth_target_m, 1.5, abs_tol=1e-6)
    s.update(ScaledPressure2(100, pressure_from_depth_hPa(1.6)))
    assert math.isclose(s.snapshot().depth_target_m, 1.5, abs_tol=1e-6)  # held
    s.note_sent(ManualControl(0, 0, 800, 0))  # pilot asks up: the target follows
    s.update(ScaledPressure2(200, pressure_from_depth_hPa(1.4)))
    assert math.isclose(s.snapshot().depth_target_m, 1.4, abs_tol=1e-6)
    s.update(hb("MANUAL"))
    assert s.snapshot().depth_target_m is None


def test_arming_mode_changes_and_failsafes_go_to_the_message_log():
    s = VehicleState()
    s.update(hb("MANUAL"))
    s.update(hb("MANUAL", armed=True, status=MAV_STATE_ACTIVE))
    s.update(StatusText(6, "Armed in MANUAL"))
    s.update(hb("MANUAL", armed=True, status=MAV_STATE_CRITICAL))
    s.update(hb("STABILIZE", armed=False, status=MAV_STATE_CRITICAL))
    texts = [m.text for m in s.snapshot().messages]
    assert "vehicle ARMED" in texts and "Armed in MANUAL" in texts
    assert "FAILSAFE: vehicle reports CRITICAL" in texts
    assert "vehicle DISARMED" in texts and "mode STABILIZE" in texts
    assert s.snapshot().failsafe


def test_link_loss_and_return_are_logged_once_each():
    s = VehicleState()
    s.set_health(LinkHealth(True, 0.2))
    s.set_health(LinkHealth(True, 3.5))
    s.set_health(LinkHealth(True, 4.0))
    s.set_health(LinkHealth(True, 0.1))
    texts = [m.text for m in s.snapshot().messages]
    assert texts == ["link up: vehicle heard", "LINK LOST: no heartbeat for 3.5 s", "link regained"]
    assert not s.snapshot().link_lost


def test_thruster_voltage_follows_the_link_rule_and_relays_are_read_from_pwm():
    s = VehicleState()
    s.update(ServoOutputRaw(0, (1900, 1100, 1500, 0, 0, 0, 0, 0)))
    s.update(SysStatus(12000, 150))
    snap = s.snapshot()
    assert snap.relay_levels == (1, -1, 0)
    assert snap.thruster_voltages_V == (12.0, -12.0, 0.0)
    assert snap.current_A == 1.5


def test_without_external_positioning_there_is_no_track_and_no_body_velocity():
    s = VehicleState()
    s.update(Attitude(0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0))
    snap = s.snapshot()
    assert snap.position_ned_m is None and snap.body_velocity_m_s is None and snap.track_ne == ()


def test_body_velocity_turns_ned_velocity_by_the_heading():
    s = VehicleState()
    s.update(Attitude(0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0))  # facing east
    s.update(LocalPositionNed(0, 1.0, 2.0, 1.0, 0.0, 0.5, 0.1))  # moving east
    u, v = s.snapshot().body_velocity_m_s
    assert math.isclose(u, 0.5, abs_tol=1e-9) and math.isclose(v, 0.0, abs_tol=1e-9)
    assert s.snapshot().track_ne[-1] == (1.0, 2.0)
    assert math.isclose(s.snapshot().heading_deg, 90.0)
