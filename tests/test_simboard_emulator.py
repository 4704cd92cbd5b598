"""The emulated board itself, tested with its own small AVR program (simboard/probe/probe.c)
rather than the ROV firmware: the UART is paced by the AVR's baud rate both ways, relay pin
changes are reported with their emulated time, the I2C parts answer at register level as
the datasheets say (absent parts NACK), A0 reads the battery through the divider, and the
watchdog resets a hung CPU and drops every pin."""

from __future__ import annotations

import struct
import time

import pytest

from rov_hil.link.serial_port import SerialPort
from rov_hil.simboard import SimBoard
from rov_hil.simboard.build import PROBE_ELF
from rov_hil.simboard.testing import require_toolchain

MPU, AK, MS = 0x68, 0x0C, 0x76


@pytest.fixture(scope="module")
def probe():
    require_toolchain()
    with SimBoard(elf=PROBE_ELF, sensors="still", battery_V=12.0) as board:
        port = SerialPort(board.path, 115200)
        time.sleep(0.1)
        port.read(65536)  # the probe's boot report, if it came after the port opened
        try:
            yield board, Probe(port)
        finally:
            port.close()


class Probe:
    def __init__(self, port) -> None:
        self.port = port

    def ask(self, request: bytes, n: int, timeout_s: float = 2.0) -> bytes:
        self.port.read(65536)  # nothing stale
        self.port.write(request)
        out = b""
        end = time.monotonic() + timeout_s
        while len(out) < n and time.monotonic() < end:
            out += self.port.read(n - len(out))
            if len(out) < n:
                time.sleep(0.002)
        assert len(out) == n, (request, out)
        return out

    def reg(self, addr: int, reg: int) -> int:
        reply = self.ask(bytes([ord("I"), addr, reg]), 2)
        assert reply[0] == ord("i")
        return reply[1]

    def write_reg(self, addr: int, reg: int, value: int) -> bool:
        return self.ask(bytes([ord("J"), addr, reg, value]), 2)[1] == 1

    def command(self, addr: int, cmd: int) -> bool:
        return self.ask(bytes([ord("M"), addr, cmd]), 2)[1] == 1

    def read(self, addr: int, n: int) -> tuple[bool, bytes]:
        reply = self.ask(bytes([ord("N"), addr, n]), 2 + n)
        return reply[1] == 1, reply[2:]


def test_bytes_cross_the_uart_both_ways_at_the_avrs_baud_rate(probe):
    board, p = probe
    assert p.ask(b"hello", 5) == b"hello"
    p.port.read(65536)
    t0_us = board.request_stats()["t_us"]
    data = p.ask(b"S\x28", 40 * 256, timeout_s=10.0)  # 10,240 bytes back to back
    t1_us = board.request_stats()["t_us"]
    assert data == bytes(range(256)) * 40
    # On the board's clock (a loaded machine may run it slower than real time): UBRR 16 with
    # U2X is 117,647 baud, 11,765 bytes/s of 8N1 frames, never faster.
    rate = len(data) / ((t1_us - t0_us) / 1e6)
    print(f"{rate:.0f} bytes per emulated second")
    assert 10_500 < rate < 11_900
    assert board.record.uart_baud == 117647


def test_relay_pin_changes_are_reported_with_the_emulated_time(probe):
    board, p = probe
    n = len(board.pins)
    assert p.ask(b"P\x15", 1) == b"p"
    assert p.ask(b"P\x00", 1) == b"p"
    new = board.pins[n:]
    assert [e.pins for e in new] == [0x15, 0x00]
    assert new[0].levels == (1, 1, 1)
    assert 0 < new[1].t_us - new[0].t_us < 200_000  # two commands apart on the emulated clock


def test_the_mpu9250_and_its_ak8963_behind_the_bypass_answer_at_register_level(probe):
    _board, p = probe
    assert p.reg(MPU, 0x75) == 0x71  # WHO_AM_I
    assert p.write_reg(MPU, 0x37, 0x00)
    assert p.reg(AK, 0x00) == 0xEE  # bypass closed: the magnetometer is not on the bus (NACK)
    assert p.write_reg(MPU, 0x37, 0x02)  # INT_PIN_CFG.BYPASS_EN
    assert p.reg(AK, 0x00) == 0x48  # WIA
    # A still level vehicle: the MPU's z (component side up) reads +1 g at +-4 g full scale.
    assert p.write_reg(MPU, 0x1C, 0x08)
    az = struct.unpack(">h", bytes([p.reg(MPU, 0x3F), p.reg(MPU, 0x40)]))[0]
    assert az == pytest.approx(8192, abs=2)


def test_the_ms5837_prom_passes_its_crc4_and_a_conversion_needs_its_time(probe):
    _board, p = probe
    from rov_hil.simboard.ms5837 import compensate, crc4

    words = []
    for i in range(7):
        assert p.command(MS, 0xA0 + 2 * i)
        ok, b = p.read(MS, 2)
        assert ok
        words.append(struct.unpack(">H", b)[0])
    assert words[0] >> 12 == crc4(words + [0])
    # D1 at OSR 4096 (9.04 ms max), read at once: 0.
    assert p.ask(bytes([ord("E"), MS, 0x48]), 5) == b"e\x01\x00\x00\x00"
    assert p.command(MS, 0x48)
    time.sleep(0.03)
    assert p.command(MS, 0x00)
    d1 = int.from_bytes(p.read(MS, 3)[1], "big")
    assert p.command(MS, 0x58)
    time.sleep(0.03)
    assert p.command(MS, 0x00)
    d2 = int.from_bytes(p.read(MS, 3)[1], "big")
    press_mbar, temp_c = compensate(words, d1, d2)
    assert press_mbar == pytest.approx(1013.25 + 98.1, abs=0.2)  # 1 m down
    assert temp_c == pytest.approx(20.0, abs=0.02)


def test_the_battery_reaches_a0_through_the_divider(probe):
    board, p = probe
    reply = p.ask(b"A", 3)
    adc = reply[1] | reply[2] << 8
    # 30 k / 10 k divider, AVcc 5 V: the datasheet's ADC = Vin * 1024 / Vref; simavr scales by 1023, one LSB lower.
    assert adc == int(12.0 / 4.0 / 5.0 * 1024) - 1
    board.set_battery(16.0)
    time.sleep(0.05)
    reply = p.ask(b"A", 3)
    assert (reply[1] | reply[2] << 8) == int(16.0 / 4.0 / 5.0 * 1024) - 1


def test_an_absent_part_does_not_answer_its_address():
    require_toolchain()
    with SimBoard(elf=PROBE_ELF, sensors="still", baro=False) as board:
        port = SerialPort(board.path, 115200)
        time.sleep(0.1)
        try:
            p = Probe(port)
            assert not p.command(MS, 0x1E)
            assert p.reg(MPU, 0x75) == 0x71
            board.set_present(imu=False, baro=True)
            time.sleep(0.05)
            assert p.reg(MPU, 0x75) == 0xEE
            assert p.command(MS, 0x1E)
        finally:
            port.close()


def test_a_hung_cpu_is_reset_by_the_watchdog_and_every_pin_drops(probe):
    board, p = probe
    assert p.ask(b"P\x3f", 1) == b"p"
    assert p.ask(b"w", 1) == b"w"  # watchdog at 60 ms, fed by the main loop
    time.sleep(0.3)
    assert len(board.record.resets) == 1  # fed: no reset
    board.hang()
    assert board.wait_for(lambda r: len(r.resets) == 2, 2.0)
    t_reset, cause = board.record.resets[-1]
    assert cause == "watchdog"
    assert t_reset - board.record.hangs[-1] == pytest.approx(65_000, abs=5_000)  # WDTO_60MS
    assert board.pins[-1].pins == 0 and board.pins[-1].t_us == t_reset
    time.sleep(0.05)
    assert p.port.read(100) == b"R\x08"  # the probe boots again and reports WDRF


def test_a_pc_at_the_wrong_baud_rate_reads_garbage():
    require_toolchain()
    with SimBoard(elf=PROBE_ELF, sensors="still") as board:
        right = SerialPort(board.path, 115200)
        right.write(b"S\x20")  # 8 kB back to back: 0.7 s of the line
        time.sleep(0.1)
        right.close()
        wrong = SerialPort(board.path, 57600)  # the same line, read at half the rate
        try:
            time.sleep(0.8)
            got = wrong.read(65536)
        finally:
            wrong.close()
    assert len(got) > 100
    assert bytes(range(64)) not in got and bytes(range(64, 128)) not in got


def test_the_ms5837_raw_values_invert_the_datasheets_compensation():
    """simboard's own check: its D1/D2 for a truth give back that truth through the
    datasheet's first- and second-order compensation, 900-4000 hPa and -5..35 degC."""
    require_toolchain()
    import subprocess

    from rov_hil.simboard.build import ensure_built

    images = ensure_built(firmware=False)
    out = subprocess.run([str(images.simboard), "--selftest"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "selftest ok" in out.stdout


def test_python_m_simboard_prints_the_port_and_stops_after_its_duration():
    require_toolchain()
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "rov_hil.simboard", "--still", "--duration", "1.5"],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 0, out.stderr
    first = out.stdout.splitlines()[0]
    assert first.startswith("simboard: the board's USB serial port is /dev/pts/") and "115200 baud" in first
