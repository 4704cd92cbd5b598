"""Both failsafes of ROV-LINK.md, timed on the vehicle clock: the emulated firmware at 3x, and
the compiled firmware on the emulated board (in real time)."""

from __future__ import annotations

import time

import pytest

from rov_hil.telemetry import (
    MAV_AUTOPILOT_INVALID,
    MAV_RESULT_ACCEPTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_TYPE_GCS,
    Attitude,
    Heartbeat,
    ServoOutputRaw,
    StatusText,
)

SPEED = 3.0  # slow enough that a 200 ms stall of a loaded CI machine stays inside the tolerance
GCS_HEARTBEAT = Heartbeat(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)


class Pilot:
    """A hand-driven ground station: explicit heartbeats and sticks, and the vehicle's clock."""

    def __init__(self, link, speed: float) -> None:
        self.link = link
        self.speed = speed
        self.vehicle_t = 0.0  # latest vehicle time seen [s]
        self.last_heartbeat_vt = None
        self.last_manual_vt = None
        self.frames = []

    def run(self, vehicle_s: float, *, heartbeats=True, manual=(1000, 0, 500, 0), until=None):
        wall_end = time.monotonic() + vehicle_s / self.speed
        next_hb = next_manual = 0.0
        while time.monotonic() < wall_end:
            now = time.monotonic()
            if heartbeats and now >= next_hb:
                self.link.send(GCS_HEARTBEAT)
                self.last_heartbeat_vt = self.vehicle_t
                next_hb = now + 0.5 / self.speed  # 2 Hz on the vehicle clock
            if manual is not None and now >= next_manual:
                self.link.manual_control(*manual)
                self.last_manual_vt = self.vehicle_t
                next_manual = now + 0.1 / self.speed
            for f in self.link.poll(0.005):
                self.frames.append(f)
                r = f.record
                if isinstance(r, Attitude):
                    self.vehicle_t = r.time_boot_ms / 1000.0
                if until is not None and until(f):
                    return f
        return None if until is not None else self.frames


def relays_off(f):
    return isinstance(f.record, ServoOutputRaw) and f.record.servo_us[:3] == (1500, 1500, 1500)


@pytest.fixture
def pilot(target):
    with target.link(speed=SPEED, heartbeat=False) as (sim, link):
        link.send(GCS_HEARTBEAT)
        yield Pilot(link, sim.speed)


# The board runs in real time: it flies the 2 s timeout only (the same code path as the 5 s default).
@pytest.mark.parametrize("target, timeout_s", [("firmware_sim", None), ("firmware_sim", 2.0), ("board", 2.0)],
                         ids=["firmware_sim-default_5s", "firmware_sim-FS_GCS_TIMEOUT_2s", "board-FS_GCS_TIMEOUT_2s"],
                         indirect=["target"])
def test_lost_gcs_heartbeat_disarms_after_fs_gcs_timeout_and_reports_critical(pilot, timeout_s):
    link = pilot.link
    if timeout_s is not None:
        assert link.param_set("FS_GCS_TIMEOUT", timeout_s).value == timeout_s
    expected = timeout_s or 5.0
    assert link.arm().result == MAV_RESULT_ACCEPTED
    pilot.run(2.0)  # driving forward with heartbeats: still armed
    assert link.latest(Heartbeat).armed
    assert link.latest(ServoOutputRaw).servo_us[:2] == (1900, 1900)
    stopped_vt = pilot.last_heartbeat_vt
    fired = pilot.run(expected + 3.0, heartbeats=False, until=relays_off)
    assert fired is not None, "GCS failsafe never fired"
    elapsed = fired.record.time_usec / 1e6 - stopped_vt
    print(f"failsafe after {elapsed:.3f} vehicle s")
    # The vehicle heard the last heartbeat a little after the latest time we had seen.
    assert expected - 0.05 <= elapsed <= expected + 0.6, elapsed
    frames = pilot.run(1.0, heartbeats=False)
    assert any(f.record.text.startswith(f"GCS failsafe: no heartbeat for {expected:.1f} s: disarmed")
               for f in frames if isinstance(f.record, StatusText))
    hb = [f.record for f in frames if isinstance(f.record, Heartbeat) and f.src_system == 1][-1]
    assert not hb.armed and hb.system_status == MAV_STATE_CRITICAL
    pilot.run(2.0)  # heartbeats back: failsafe cleared, vehicle stays disarmed
    assert link.latest(Heartbeat).system_status != MAV_STATE_CRITICAL
    assert not link.latest(Heartbeat).armed


def test_no_gcs_failsafe_while_heartbeats_keep_coming(pilot):
    link = pilot.link
    assert link.arm().result == MAV_RESULT_ACCEPTED
    pilot.run(8.0)
    assert link.latest(Heartbeat).armed
    assert link.latest(ServoOutputRaw).servo_us[:2] == (1900, 1900)
    assert not any(isinstance(f.record, StatusText) and "failsafe" in f.record.text for f in pilot.frames)


def test_missing_pilot_input_goes_neutral_then_disarms_after_fs_pilot_timeout(pilot):
    link = pilot.link
    assert link.arm().result == MAV_RESULT_ACCEPTED
    pilot.run(1.5)
    assert link.latest(ServoOutputRaw).servo_us[:2] == (1900, 1900)
    stopped_vt = pilot.last_manual_vt
    fired = pilot.run(6.0, manual=None, until=relays_off)
    assert fired is not None, "pilot-input failsafe never fired"
    elapsed = fired.record.time_usec / 1e6 - stopped_vt
    print(f"failsafe after {elapsed:.3f} vehicle s")
    assert 3.0 - 0.05 <= elapsed <= 3.0 + 0.6, elapsed
    pilot.run(1.0, manual=None)
    texts = [f.record.text for f in pilot.frames if isinstance(f.record, StatusText)]
    assert "Pilot failsafe: no input 3.0 s: neutral, disarmed" in texts
    assert not link.latest(Heartbeat).armed
    assert link.latest(Heartbeat).system_status == MAV_STATE_CRITICAL


def test_pilot_input_failsafe_watches_only_manual_mode(pilot):
    link = pilot.link
    assert link.set_mode("ALT_HOLD").result == MAV_RESULT_ACCEPTED
    assert link.arm().result == MAV_RESULT_ACCEPTED
    pilot.run(5.0, manual=None)
    assert link.latest(Heartbeat).armed
    assert link.latest(Heartbeat).custom_mode == 2
