"""The firmware's UART: paced to the baud rate, a plan that does not fit is skipped and
counted, and a wrong baud rate on the other end gives only garbage. The plan at 115200 and
the wrong baud run on the emulated firmware and on the compiled firmware on the emulated
board (whose UART is the AVR's, paced by simavr); a 9600-baud firmware is firmware_sim's
alone (the board's baud rate is fixed in its image)."""

from __future__ import annotations

import os
import time

import pytest

from rov_hil.firmware_sim.uart import FdTransport, Uart, resample
from rov_hil.link.pty_pair import PtyPair, collect, sim_link
from rov_hil.link.vehicle_link import LinkTimeout, VehicleLink
from rov_hil.telemetry import Attitude, Heartbeat, SysStatus

SPEED = 5.0


def line_figures(frames):
    """Bytes per vehicle second and ATTITUDE per vehicle second, from the vehicle clock."""
    vehicle = [f for f in frames if f.src_system == 1]
    att = [f.record.time_boot_ms for f in vehicle if isinstance(f.record, Attitude)]
    t0, t1 = att[0] / 1000.0, att[-1] / 1000.0
    first = next(i for i, f in enumerate(vehicle) if isinstance(f.record, Attitude))
    last = max(i for i, f in enumerate(vehicle) if isinstance(f.record, Attitude))
    nbytes = sum(len(f.raw) for f in vehicle[first + 1:last + 1])
    return nbytes / (t1 - t0), (len(att) - 1) / (t1 - t0)


def test_at_115200_baud_the_whole_plan_goes_out_paced_below_the_line_rate(target):
    with target.link(speed=SPEED) as (sim, link):
        collect(link, 0.3)
        frames = collect(link, 3.0 / sim.speed)
    bytes_per_s, att_hz = line_figures(frames)
    assert att_hz == pytest.approx(50.0, abs=2.0)
    assert 4000 < bytes_per_s < 0.75 * 11520  # the plan is about half the line
    sys_status = [f.record for f in frames if isinstance(f.record, SysStatus)]
    assert sys_status and sys_status[-1].drop_rate_comm == 0


def test_a_plan_that_does_not_fit_9600_baud_falls_behind_visibly():
    with sim_link(speed=SPEED, baud=9600) as (sim, link):
        collect(link, 0.3)
        frames = collect(link, 4.0 / SPEED)
    bytes_per_s, att_hz = line_figures(frames)
    assert bytes_per_s <= 960 * 1.05  # never faster than the line
    assert att_hz < 25.0  # the 50 Hz stream is thinned, not queued without end
    vehicle = [f.record for f in frames if f.src_system == 1]
    drops = [r.drop_rate_comm for r in vehicle if isinstance(r, SysStatus)]
    assert drops and drops[-1] > 2000  # > 20 % of the due telemetry skipped, and said so
    assert sum(isinstance(r, Heartbeat) for r in vehicle) >= 3  # heartbeats still at 1 Hz


def test_a_ground_station_at_the_wrong_baud_sees_only_unreadable_data(target):
    with target.vehicle(speed=SPEED, baud=115200) as sim:
        link = VehicleLink.open(sim.path, 57600, heartbeat_period_s=None)
        try:
            # What the firmware wrote before this end set 57600 waited in the pty at the
            # pair's own 115200; a real port keeps nothing from before it was opened.
            while link.port.read(65536):
                pass
            with pytest.raises(LinkTimeout, match=r"only unreadable data .* at 57600 baud.*wrong --baud"):
                link.wait_heartbeat(1.5)
            assert link.health().bad_bytes > 100
        finally:
            link.close()


def read_all(f, n: int, timeout_s: float = 2.0) -> bytes:
    """Read n bytes from a non-blocking file (a pty hands data over asynchronously)."""
    out = b""
    end = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < end:
        chunk = f.read(n - len(out))
        if chunk:
            out += chunk
        else:
            time.sleep(0.005)
    return out


def test_a_frame_leaves_the_uart_only_after_its_time_on_the_line():
    with PtyPair() as pty:
        uart = Uart(FdTransport(os.dup(pty.master)), 115200)
        frame = bytes(range(256)) * 4  # 1024 bytes = 88.9 ms at 115200 baud
        uart.send(frame, 0.0)
        assert uart.service(0.080) == pytest.approx(1024 * 10 / 115200)
        with open(pty.path, "rb", buffering=0) as slave:
            os.set_blocking(slave.fileno(), False)
            time.sleep(0.05)
            assert slave.read(2048) is None  # nothing written yet
            assert uart.service(0.090) is None
            assert read_all(slave, len(frame)) == frame
        uart.transport.close()


def test_urgent_frames_overtake_queued_telemetry_but_not_the_frame_on_the_line():
    with PtyPair() as pty:
        uart = Uart(FdTransport(os.dup(pty.master)), 115200)
        uart.send(b"A" * 100, 0.0)
        uart.send(b"B" * 100, 0.0)
        uart.service(0.0005)  # A is on the line (until 8.7 ms), B waits
        uart.send_urgent(b"U" * 10, 0.001)
        uart.service(1.0)
        with open(pty.path, "rb", buffering=0) as slave:
            os.set_blocking(slave.fileno(), False)
            assert read_all(slave, 210) == b"A" * 100 + b"U" * 10 + b"B" * 100
        uart.transport.close()


def test_resampling_at_the_wrong_rate_garbles_and_at_the_right_rate_is_exact():
    data = os.urandom(500)
    assert resample(data, 115200, 115200) == data
    assert resample(data, 115200, 116500) == data  # 1 % off still samples right
    wrong = resample(data, 115200, 57600)
    assert wrong != data and len(wrong) < len(data)
