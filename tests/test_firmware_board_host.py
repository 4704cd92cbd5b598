"""The board firmware (firmware/) builds for the ATmega2560 within its RAM budget, its logic
passes its host-native tests, its relay logic is the model's, and the image boots on an
emulated ATmega2560.

The AVR toolchain is installed by CI (.ci/run -> tools/debian-packages.sh): these tests are
skipped only on a developer's machine without avr-gcc, never in CI.
"""

from __future__ import annotations

import fcntl
import os
import random
import re
import shutil
import subprocess
from contextlib import contextmanager
from pathlib import Path

import pytest

from hil.model.relays import RelayBank

ROOT = Path(__file__).resolve().parent.parent
FIRMWARE = ROOT / "firmware"
RAM_BUDGET_BYTES = 6144
LOCK = ROOT / "simboard" / ".build.lock"  # the lock simboard.build takes around make


def _require_toolchain(*tools: str) -> None:
    missing = [t for t in ("make", "g++", "avr-gcc", *tools) if shutil.which(t) is None]
    if missing and not os.environ.get("CI"):
        pytest.skip(f"the board firmware needs {', '.join(missing)} (apt-get install gcc-avr avr-libc simavr make g++)")


@contextmanager
def _build_lock():
    LOCK.parent.mkdir(exist_ok=True)
    fd = os.open(LOCK, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _make(*target: str, timeout: float = 600) -> subprocess.CompletedProcess:
    with _build_lock():
        return subprocess.run(["make", "--no-print-directory", "-C", str(FIRMWARE), *target], capture_output=True, text=True, timeout=timeout)


def test_the_image_builds_and_its_static_ram_fits_the_budget():
    _require_toolchain()
    out = _make()
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    ram = re.search(r"^RAM: (\d+) bytes", out.stdout, re.M)
    flash = re.search(r"^flash: (\d+) bytes", out.stdout, re.M)
    assert ram and flash, f"make printed no flash/RAM use:\n{out.stdout[-1000:]}"
    assert int(ram.group(1)) <= RAM_BUDGET_BYTES, f"data + bss {ram.group(1)} B over the {RAM_BUDGET_BYTES} B budget"
    assert int(flash.group(1)) < 256 * 1024
    assert (FIRMWARE / "build" / "rov.elf").stat().st_size > 0
    hex_lines = (FIRMWARE / "build" / "rov.hex").read_text().splitlines()
    assert hex_lines[0].startswith(":") and hex_lines[-1] == ":00000001FF"
    # The MAVLink headers are generated, not committed.
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "firmware"], capture_output=True, text=True).stdout
    assert "mavlink_helpers.h" not in tracked and "build/" not in tracked


def test_the_host_tests_of_the_firmware_logic_pass():
    _require_toolchain()
    out = _make("host-test")
    last = [ln for ln in out.stdout.splitlines() if ln.strip()][-1:] or ["(no output)"]
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    m = re.fullmatch(r"(\d+) passed, 0 failed", last[0])
    assert m and int(m.group(1)) >= 28, last[0]


def _trace(lines: list[str]) -> list[tuple[int, int, int]]:
    exe = FIRMWARE / "build" / "relay-trace"
    out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return [tuple(int(v) for v in ln.split()) for ln in out.stdout.splitlines()]


@pytest.mark.parametrize("mode", ["proportional", "threshold"])
def test_the_firmware_relay_logic_is_the_models(mode):
    """The C++ port and hil/model/relays.py on the same demands give the same levels (the
    firmware keeps time in integer milliseconds and float32: a rare switch one 5 ms tick
    apart at an exact threshold is the only difference allowed)."""
    _require_toolchain()
    out = _make("relay-trace")
    assert out.returncode == 0, out.stderr
    rng = random.Random(12)
    dwell, on, off, cycle = 0.05, 0.5, 0.25, 0.2
    model = RelayBank(3, min_dwell_s=dwell, mode=mode, on_threshold=on, off_threshold=off, cycle_s=cycle)
    lines = [f"{0 if mode == 'proportional' else 1} {dwell} {on} {off} {cycle}"]
    expected = []
    demands = [0.0, 0.0, 0.0]
    for k in range(12000):  # 60 s at the 200 Hz control tick
        t_ms = 5 * k
        if k % 97 == 0:
            # Steps, sign changes and full levels, the cases the relay logic branches on. (Demands
            # such as 0.5 or 0.75 make the error integral land exactly on the hysteresis, where
            # float32 and float64 round to different sides: the same algorithm, a tick apart.)
            demands = [rng.choice((-1.0, 0.0, 1.0, rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.2, 0.2)))
                       for _ in range(3)]
        if k % 1500 == 1499:
            lines.append(f"{t_ms} off")
            expected.append(model.force(t_ms / 1000.0, (0, 0, 0)))
            continue
        lines.append(f"{t_ms} {demands[0]!r} {demands[1]!r} {demands[2]!r}")
        expected.append(model.command(t_ms / 1000.0, demands))
    got = _trace(lines)
    assert len(got) == len(expected)
    agree = sum(g == tuple(e) for g, e in zip(got, expected)) / len(got)
    switches = lambda seq: sum(a != b for a, b in zip(seq, seq[1:]))
    assert agree >= 0.995, f"levels agree in {agree:.2%} of the ticks"
    assert abs(switches(got) - switches([tuple(e) for e in expected])) <= max(3, switches(got) // 50)
    if mode == "threshold":
        assert agree == 1.0


def test_the_image_boots_on_an_emulated_atmega2560_with_no_sensor_and_says_so():
    """A smoke test on plain simavr (simboard/ runs it properly, with the sensors)."""
    _require_toolchain("simavr")
    assert _make().returncode == 0
    try:
        out = subprocess.run(["simavr", "-m", "atmega2560", "-f", "16000000", str(FIRMWARE / "build" / "rov.elf")],
                             capture_output=True, timeout=4)
        text = out.stdout + out.stderr
    except subprocess.TimeoutExpired as exc:  # simavr runs until stopped
        text = (exc.stdout or b"") + (exc.stderr or b"")
    for words in (b"ROV board 1.0 ready", b"IMU missing: no MPU-9250 at 0x68", b"Depth sensor missing: no MS5837 at 0x76"):
        assert words in text, f"{words!r} not in the emulated board's UART output"
