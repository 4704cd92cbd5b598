"""Link health: message rates, loss from sequence gaps, bad data, heartbeat age, command RTT."""

from __future__ import annotations

import threading
import time

import pytest

from rov_hil.link.frame_codec import Codec
from rov_hil.link.pty_pair import PtyPair, collect
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.telemetry import (
    MAV_AUTOPILOT_GENERIC,
    MAV_STATE_STANDBY,
    MAV_TYPE_SUBMARINE,
    Attitude,
    Heartbeat,
    ServoOutputRaw,
)

VEHICLE_HB = Heartbeat(MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, 1, 19, MAV_STATE_STANDBY)


@pytest.fixture
def fake_vehicle():
    """A pty whose far end this test writes by hand, and a link on its slave end."""
    with PtyPair() as pty:
        link = VehicleLink.open(pty.path, 115200, heartbeat_period_s=None)
        try:
            yield pty, link, Codec(1, 1)
        finally:
            link.close()


def test_sequence_gaps_count_as_lost_frames(fake_vehicle):
    pty, link, codec = fake_vehicle
    sent = 0
    for i in range(100):
        raw = codec.encode(Attitude(i, 0, 0, 0, 0, 0, 0))
        if i % 10 == 3:
            continue  # lost on the way: its sequence number never arrives
        pty.write_master(raw)
        sent += 1
    collect(link, 0.3)
    h = link.health()
    assert h.received == sent == 90
    assert h.lost == 10
    assert h.loss_pct == pytest.approx(10.0)


def test_garbage_counts_as_bad_bytes_and_the_frames_around_it_still_arrive(fake_vehicle):
    pty, link, codec = fake_vehicle
    pty.write_master(codec.encode(VEHICLE_HB) + bytes(range(1, 200)) + codec.encode(VEHICLE_HB))
    frames = collect(link, 0.3)
    assert sum(isinstance(f.record, Heartbeat) for f in frames) == 2
    h = link.health()
    assert h.bad_bytes >= 150
    assert h.lost == 0


def test_heartbeat_age_grows_when_the_vehicle_falls_silent(fake_vehicle):
    pty, link, codec = fake_vehicle
    assert link.health().heartbeat_age_s is None
    assert link.health().link_lost
    pty.write_master(codec.encode(VEHICLE_HB))
    collect(link, 1.0, until=lambda f: isinstance(f.record, Heartbeat))
    assert link.health().heartbeat_age_s < 0.1
    assert not link.health().link_lost
    time.sleep(0.5)
    assert 0.5 <= link.health().heartbeat_age_s < 1.0


def test_rates_round_trip_time_and_byte_counts_against_the_firmware(target):
    with target.link(speed=1.0) as (sim, link):
        collect(link, 1.5)
        ack = link.arm()
        h = link.health()
    assert ack.result == 0
    assert h.rates_hz["ATTITUDE"] == pytest.approx(50, rel=0.15)
    assert h.rates_hz["SERVO_OUTPUT_RAW"] == pytest.approx(50, rel=0.15)
    assert h.rates_hz["SCALED_PRESSURE2"] == pytest.approx(10, rel=0.3)
    assert h.rates_hz["HEARTBEAT"] == pytest.approx(1, abs=0.6)
    assert 0.0 < h.command_rtt_s < 0.05
    assert h.lost == 0 and h.crc_errors == 0
    assert h.rx_bytes > 5000 and h.tx_bytes > 0
    assert h.connected


def test_a_console_thread_polls_while_another_thread_commands(target):
    """poll() in one thread, arm()/param_get() in another: replies reach the caller and
    the polling thread still sees every frame (no sequence gaps)."""
    with target.link(speed=5.0) as (sim, link):
        stop = threading.Event()
        seen = []

        def console():
            while not stop.is_set():
                seen.extend(link.poll(0.01))

        t = threading.Thread(target=console)
        t.start()
        try:
            assert link.arm().result == 0
            assert link.param_get("FS_PILOT_TIMEOUT").value == 3.0
            assert link.param_set("FS_PILOT_TIMEOUT", 4.0).value == 4.0
            link.manual_control(1000, 0, 500, 0)
            time.sleep(0.3)
        finally:
            stop.set()
            t.join(2)
        assert link.health().lost == 0
        assert any(isinstance(f.record, ServoOutputRaw) and f.record.servo_us[:2] == (1900, 1900) for f in seen)
