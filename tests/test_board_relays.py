"""The relay pins of the emulated board, running the compiled firmware image: what PORTA
drives, read from the emulator at every register write, against what the firmware reports
and what the contacts' safety contract demands.

- SERVO_OUTPUT_RAW agrees with the pins at every change (it reports the pins, stamped with
  the firmware's micros() of the pin write);
- a reversal is ENABLE low, >= 20 ms dead time, REVERSE, then ENABLE; REVERSE never changes
  with its ENABLE high;
- every relay is low while disarmed, on a failsafe, after a watchdog reset, and within 0.5 s
  of a hang;
- with no sensor on the bus the board boots, heartbeats, names what is missing, refuses to
  arm outside HIL and keeps answering the link.
"""

from __future__ import annotations

import bisect
import statistics
import time

import pytest

from rov_hil.link.pty_pair import collect
from rov_hil.simboard import board_link, check_contacts, levels_from_pins
from rov_hil.simboard.relays import enable_bit, reverse_bit
from rov_hil.simboard.testing import require_toolchain
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    Heartbeat,
    ServoOutputRaw,
    StatusText,
    SysStatus,
)

ENABLE_MASK = enable_bit(0) | enable_bit(1) | enable_bit(2)
GYRO_ACCEL, MAG, PRESSURE = 0x3, 0x4, 0x8


def of(frames, cls):
    return [f.record for f in frames if isinstance(f.record, cls) and f.src_system == 1]


def texts(frames):
    return [t.text for t in of(frames, StatusText)]


def sensors_present(frames) -> int:
    """SYS_STATUS.onboard_control_sensors_present of the last report: the payload's first
    uint32 (MAVLink 2 header is 10 bytes; hil's SysStatus record does not carry the bits)."""
    raw = [f.raw for f in frames if isinstance(f.record, SysStatus) and f.src_system == 1][-1]
    payload = raw[10:10 + raw[1]] + bytes(4)
    return int.from_bytes(payload[:4], "little")


def resets_us(board) -> set[int]:
    return {t for t, _cause in board.record.resets}


@pytest.fixture(scope="module")
def flown():
    """One board, armed and driven through partial demands, reversals and yaw for 8 s:
    (board, frames, pins during the flight)."""
    require_toolchain()
    with board_link() as (board, link):
        assert link.arm().result == MAV_RESULT_ACCEPTED
        n0 = len(board.pins)
        frames = []
        for manual in ((1000, 0, 500, 0), (-1000, 0, 500, 0), (400, 0, 300, 150), (0, 0, 500, 1000),
                       (0, 0, 500, -1000), (-300, 0, 800, 400), (1000, 0, 0, 0), (0, 0, 1000, -600)):
            frames += collect(link, 1.0, manual=manual)
        frames += collect(link, 0.05, manual=(1000, 0, 0, 1000))
        assert link.disarm().result == MAV_RESULT_ACCEPTED
        n_disarmed = len(board.pins)
        frames += collect(link, 1.5, manual=(1000, 0, 0, 1000))  # full sticks, disarmed
        board.disarmed_at = n_disarmed - n0
        yield board, frames, board.pins[n0:]


def test_servo_output_raw_reports_the_pins_at_every_change(flown):
    board, frames, pins = flown
    servos = of(frames, ServoOutputRaw)
    enable_changes = [ev for prev, ev in zip(pins, pins[1:]) if (prev.pins ^ ev.pins) & ENABLE_MASK]
    assert len(enable_changes) >= 20, "the flight should switch relays often"
    # The firmware's micros() and the emulator's clock differ by the boot time: find the
    # offset from the reports sent at ENABLE changes (their stamp is the pin write).
    change_reports = [s for a, s in zip(servos, servos[1:]) if a.levels != s.levels]
    times = [ev.t_us for ev in pins]
    offsets = []
    for s in change_reports:
        i = bisect.bisect_left(times, s.time_usec)
        near = [ev for ev in pins[max(0, i - 50):i + 400] if ev.levels == s.levels]
        if near:
            offsets.append(min((ev.t_us - s.time_usec for ev in near), key=abs))
    offset = statistics.median(offsets)
    assert 0 <= offset < 2_000_000
    # Every report, periodic or at a change, shows the pins as they were at its stamp.
    for s in servos:
        i = bisect.bisect_right(times, s.time_usec + offset + 50) - 1
        if i < 0:
            continue
        assert levels_from_pins(pins[i].pins) == s.levels, (s, pins[i], offset)
        assert set(s.servo_us[:3]) <= {1100, 1500, 1900}
    # Every ENABLE change was reported in its own tick, stamped with the pin write.
    stamps = sorted(s.time_usec + offset for s in change_reports)
    for ev in enable_changes:
        j = bisect.bisect_left(stamps, ev.t_us - 200)
        assert j < len(stamps) and abs(stamps[j] - ev.t_us) <= 200, f"no SERVO_OUTPUT_RAW for {ev}"


def test_reversals_drop_enable_wait_the_dead_time_then_reverse(flown):
    board, _frames, pins = flown
    assert check_contacts(pins, resets_us=resets_us(board)) == []
    assert board.contact_violations() == []  # the whole session, boot included
    # The port thruster went forward -> reverse: see the whole sequence on its two pins.
    en, rev = enable_bit(0), reverse_bit(0)
    seen = 0
    for a, b, c in zip(pins, pins[1:], pins[2:]):
        if (a.pins & en) and not (a.pins & rev) and not (b.pins & en) and (c.pins & rev) and not (c.pins & en):
            assert c.t_us - b.t_us >= 20_000  # dead time after ENABLE went low
            after = [ev for ev in pins if ev.t_us > c.t_us and ev.pins & en]
            assert after and after[0].pins & rev  # then ENABLE again, now in reverse
            seen += 1
    assert seen >= 1, "no forward-to-reverse transition of the port thruster in the flight"


def test_every_relay_is_low_after_disarm_and_stays_low_whatever_the_sticks(flown):
    board, frames, pins = flown
    after = pins[board.disarmed_at:]
    # At the disarm ENABLE went low; REVERSE follows after the dead time; nothing rises again.
    assert all(not (b.pins & ~a.pins) for a, b in zip(pins[board.disarmed_at - 1:], after))
    assert pins[-1].pins == 0 and board.pin_state == 0
    assert not of(frames, Heartbeat)[-1].armed


def test_from_power_on_through_boot_and_while_disarmed_no_relay_moves():
    require_toolchain()
    with board_link() as (board, link):
        frames = collect(link, 1.5, manual=(1000, 0, 0, 1000))
        # Not one pin driven high since power-on: reset, boot, sensor probing, demands.
        assert board.pins == [] and board.pin_state == 0
        assert all(s.servo_us[:3] == (1500, 1500, 1500) for s in of(frames, ServoOutputRaw))


def test_a_gcs_failsafe_drops_every_relay():
    require_toolchain()
    with board_link() as (board, link):
        assert link.param_set("FS_GCS_TIMEOUT", 1.0).value == 1.0
        assert link.arm().result == MAV_RESULT_ACCEPTED
        collect(link, 0.5, manual=(1000, 0, 0, 0))
        assert board.levels == (1, 1, 1)
        link.heartbeat_period_s = None  # the ground station falls silent, the sticks go on
        frames = collect(link, 3.0, manual=(1000, 0, 0, 0), until=lambda f: isinstance(f.record, StatusText)
                         and f.record.text.startswith("GCS failsafe"))
        frames += collect(link, 0.2, manual=(1000, 0, 0, 0))
        assert any(t.startswith("GCS failsafe: no heartbeat for 1.0 s") for t in texts(frames))
        assert board.pin_state == 0
        assert check_contacts(board.pins, resets_us=resets_us(board)) == []


def test_a_hung_loop_is_reset_by_the_watchdog_and_drops_the_relays_within_half_a_second():
    require_toolchain()
    with board_link() as (board, link):
        assert link.arm().result == MAV_RESULT_ACCEPTED
        collect(link, 0.5, manual=(1000, 0, 0, 0))
        assert board.pin_state != 0
        board.hang()
        assert board.wait_for(lambda r: len(r.resets) >= 2, 2.0), "the watchdog never reset the hung board"
        t_reset, cause = board.record.resets[-1]
        t_hang = board.record.hangs[-1]
        assert cause == "watchdog"
        assert t_reset - t_hang <= 500_000  # WDTO_250MS
        low = [ev for ev in board.pins if ev.t_us >= t_hang and ev.pins == 0]
        assert low and low[0].t_us - t_hang <= 500_000
        # It boots again, disarmed with every relay low, says why, and answers the link.
        frames = collect(link, 3.0, manual=(1000, 0, 0, 0), until=lambda f: isinstance(f.record, StatusText)
                         and f.record.text.startswith("Watchdog reset"))
        frames += collect(link, 1.5, manual=(1000, 0, 0, 0))
        assert "Watchdog reset: the loop hung, relays were dropped" in texts(frames)
        assert not of(frames, Heartbeat)[-1].armed
        assert [ev.pins for ev in board.pins if ev.t_us > t_reset] in ([], [0])
        assert link.param_get("RESET_CAUSE").value == 8.0


def test_with_no_sensor_on_the_bus_the_board_boots_names_them_and_refuses_to_arm():
    require_toolchain()
    with board_link(imu=False, baro=False, sensors="still") as (board, link):
        frames = collect(link, 11.0, until=lambda f: isinstance(f.record, StatusText)
                         and f.record.text.startswith("Depth sensor missing"))
        frames += collect(link, 1.2)
        said = texts(frames)
        assert "IMU missing: no MPU-9250 at 0x68" in said
        assert "Depth sensor missing: no MS5837 at 0x76" in said
        beats = of(frames, Heartbeat)
        assert beats and beats[-1].type == 12
        assert sensors_present(frames) & (GYRO_ACCEL | MAG | PRESSURE) == 0
        ack = link.arm()
        assert ack.result == MAV_RESULT_DENIED
        frames = collect(link, 0.3)
        assert "Arm refused: IMU missing (MPU-9250)" in texts(frames)
        assert link.param_get("FS_GCS_TIMEOUT").value == 5.0  # still answering the link
        assert board.pin_state == 0
        # The cable is fixed: the board finds the parts at its next look (every 10 s) and arms.
        board.set_present(imu=True, baro=True)
        frames = collect(link, 12.0, until=lambda f: isinstance(f.record, StatusText)
                         and f.record.text.startswith("Depth sensor MS5837-30BA found"))
        frames += collect(link, 1.2)
        assert {"IMU MPU-9250 found", "Depth sensor MS5837-30BA found"} <= set(texts(frames))
        assert link.arm().result == MAV_RESULT_ACCEPTED


def test_with_no_sensor_on_the_bus_hil_sensor_lets_it_arm():
    require_toolchain()
    from rov_hil.model import load_vehicle
    from rov_hil.sim.hil_bridge import HilBridge

    with board_link(imu=False, baro=False, sensors="hil") as (board, link):
        bridge = HilBridge(link, load_vehicle())
        end = time.monotonic() + 1.5
        frames = []
        while time.monotonic() < end:
            got = link.poll(0.005)
            bridge.update(got)
            frames += got
        assert "HIL: sensors from HIL_SENSOR" in texts(frames)
        assert link.arm().result == MAV_RESULT_ACCEPTED
