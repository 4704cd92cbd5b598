"""Unplugging mid-flight: the serial device vanishes (its node closes, its path goes) and
comes back as a new device at the same path, as a USB adapter re-enumerating to
/dev/ttyACM0 does. The ground station sees the loss at once and reconnects by itself, the
firmware's GCS failsafe disarms within FS_GCS_TIMEOUT meanwhile, and the .tlog stays
readable to its last record, also after kill -9 of the ground station."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rov_hil.link.frame_codec import FrameParser
from rov_hil.link.pty_pair import SimVehicle, UnpluggableLine, collect
from rov_hil.link.serial_port import PortLost
from rov_hil.link.tlog import TlogReading, read_tlog
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.telemetry import Attitude, Heartbeat, ServoOutputRaw, StatusText

SPEED = 4.0


def test_an_unplugged_device_is_seen_at_once_the_vehicle_fails_safe_and_the_link_comes_back(tmp_path):
    tlog = tmp_path / "unplug.tlog"
    # Pilot-input failsafe off, so the GCS failsafe is the one that acts (it would fire at 3 s).
    with SimVehicle(speed=SPEED, params={"FS_PILOT_INPUT": 0}) as sim, \
            UnpluggableLine(sim.path, tmp_path / "ttyROV") as line:
        link = VehicleLink.open(line.path, 115200, tlog=tlog, heartbeat_period_s=0.1 / SPEED)
        try:
            link.wait_heartbeat(5.0)
            assert link.arm().result == 0
            collect(link, 1.0 / SPEED, manual=(1000, 0, 500, 0), manual_period_s=0.2 / SPEED)
            assert link.latest(ServoOutputRaw).servo_us[:2] == (1900, 1900)
            last_vt = link.latest(Attitude).time_boot_ms / 1000.0

            unplugged_at = time.monotonic()
            line.unplug()
            with pytest.raises(PortLost, match="lost the port"):
                while time.monotonic() - unplugged_at < 1.0:
                    link.poll(0.01)
            noticed_s = time.monotonic() - unplugged_at
            assert noticed_s < 0.2, noticed_s
            assert not link.health().connected and link.health().link_lost
            link.manual_control(800, 0, 500, 0)  # a pilot still pushing the stick: dropped, not an error
            assert link.dropped_while_lost == 1
            while time.monotonic() - unplugged_at < 6.0 / SPEED:  # longer than FS_GCS_TIMEOUT (5 s)
                assert link.poll(0.02) == []
            assert not Path(line.path).exists()

            line.plug()
            frames = collect(link, 3.0, until=lambda f: isinstance(f.record, StatusText) and "cleared" in f.record.text)
            fresh = collect(link, 2.0, until=lambda f: isinstance(f.record, Heartbeat) and f.src_system == 1)
            assert link.health().connected and link.reconnects == 1
            beats = [f.record for f in fresh if isinstance(f.record, Heartbeat) and f.src_system == 1]
            assert beats and not beats[-1].armed
            assert "GCS heartbeat back: GCS failsafe cleared" in [f.record.text for f in frames
                                                                  if isinstance(f.record, StatusText)]
            notices = link.take_notices()
            assert notices[0].startswith(f"lost the port {line.path}") and "reconnecting" in notices[0]
            assert notices[1].startswith(f"reconnected to {line.path} after ")
        finally:
            link.close()
        # What the firmware said while nobody could hear it: the failsafe, on time.
        unheard = FrameParser().feed(bytes(line.unheard))
    texts = [f.record.text for f in unheard if isinstance(f.record, StatusText)]
    assert "GCS failsafe: no heartbeat for 5.0 s: disarmed" in texts, texts
    off = next(
        f.record for f in unheard if isinstance(f.record, ServoOutputRaw) and f.record.servo_us[:2] == (1500, 1500)
    )
    elapsed = off.time_usec / 1e6 - last_vt
    assert 4.8 <= elapsed <= 5.6, elapsed
    damage = TlogReading()
    entries = list(read_tlog(tlog, damage))
    assert damage.clean
    # Both sides of the outage: the log's longest silence is the 1.5 s (6 s / SPEED) unplugged,
    # with records before and after it.
    silences_us = [b.t_wall_usec - a.t_wall_usec for a, b in zip(entries, entries[1:])]
    assert 1.4e6 < max(silences_us) < 3.0e6, max(silences_us)


def test_the_console_shows_the_unplugging_at_once_and_the_link_regained(tmp_path):
    from rov_hil.console.app import build_app
    from rov_hil.console.widgets import LinkHealthPanel

    with SimVehicle(speed=2.0) as sim, UnpluggableLine(sim.path, tmp_path / "ttyROV") as line:
        link = VehicleLink.open(line.path, 115200, heartbeat_period_s=0.5)
        app = build_app(link)

        async def scenario():
            async with app.run_test(size=(120, 36)) as pilot:
                panel = app.screen.query_one(LinkHealthPanel)

                async def until(cond, timeout_s):
                    end = time.monotonic() + timeout_s
                    while time.monotonic() < end and not cond():
                        await pilot.pause(0.02)
                    return cond()

                # panel.health: (connected, heartbeat age, link lost, ...)
                assert await until(lambda: panel.health is not None and not panel.health[2], 5.0)
                t0 = time.monotonic()
                line.unplug()
                assert await until(lambda: not panel.health[0], 2.0)  # the panel: DISCONNECTED
                shown_s = time.monotonic() - t0
                line.plug()
                assert await until(lambda: panel.health[0] and not panel.health[2], 4.0)
                msgs = [m.text for m in app.state.snapshot().messages]
                return shown_s, msgs

        try:
            shown_s, msgs = asyncio.run(scenario())
        finally:
            link.close()
    # from the failed read, not from 3 s without a heartbeat (a loaded machine may add a frame or two)
    assert shown_s < 1.0, shown_s
    assert any(m.startswith("link read failed: lost the port") for m in msgs), msgs
    assert "LINK LOST: disconnected" in msgs and "link regained" in msgs


def test_hil_run_reconnects_by_itself_when_a_rebooted_board_returns_at_the_same_path(tmp_path):
    device = tmp_path / "ttyACM0"
    tlog = tmp_path / "reboot.tlog"
    first = SimVehicle()
    first.start()
    os.symlink(first.path, device)
    second = SimVehicle(seed=1)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rov_hil.cli.main",
            "run",
            "--port",
            str(device),
            "--headless",
            "--duration",
            "6.5",
            "--tlog",
            str(tlog),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    try:
        assert proc.stdout.readline().startswith("hil run: vehicle MANUAL disarmed")
        time.sleep(1.5)
        first.stop()  # the board goes: its pty closes, the path goes
        device.unlink()
        time.sleep(1.5)
        second.start()  # back, as a new device node
        os.symlink(second.path, device.with_suffix(".new"))
        os.replace(device.with_suffix(".new"), device)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
        first.stop()
        second.stop()
    assert proc.returncode == 0, err
    lines = out.splitlines()
    lost = next(i for i, ln in enumerate(lines) if ln.startswith(f"hil run: lost the port {device}"))
    back = next(i for i, ln in enumerate(lines) if ln.startswith(f"hil run: reconnected to {device} after "))
    assert lost < back
    assert any("DISCONNECTED" in ln for ln in lines[lost:back])
    after = [ln for ln in lines[back:] if ln.startswith("t ")]
    assert after and "LINK LOST" not in after[-1] and "DISCONNECTED" not in after[-1], after
    damage = TlogReading()
    beats = [
        e.frame.record
        for e in read_tlog(tlog, damage)
        if isinstance(e.frame.record, Attitude) and e.frame.src_system == 1
    ]
    assert damage.clean
    resets = sum(1 for a, b in zip(beats, beats[1:]) if b.time_boot_ms < a.time_boot_ms)
    assert resets == 1  # the second board's clock starts again: both flights are in the log
    from rov_hil.console import rrd_check

    ok, msg = rrd_check.verify(tlog.with_suffix(".rrd"))
    assert ok, msg


def mavlogdump_count(path: Path) -> int:
    tool = shutil.which("mavlogdump.py") or str(Path(sys.executable).parent / "mavlogdump.py")
    out = subprocess.run(
        [sys.executable, tool, "--format", "json", str(path)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    return sum(1 for line in out.stdout.splitlines() if line.startswith("{") and json.loads(line))


def test_after_kill_9_of_hil_run_the_tlog_is_readable_to_its_last_record(tmp_path):
    tlog = tmp_path / "killed.tlog"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rov_hil.cli.main",
            "run",
            "--sim",
            "--headless",
            "--duration",
            "30",
            "--tlog",
            str(tlog),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    try:
        assert proc.stdout.readline().startswith("hil run: vehicle")
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        while not proc.stdout.readline().startswith("t "):  # a status line: a second of flight logged
            pass
        time.sleep(0.7)
        proc.send_signal(signal.SIGKILL)
        killed_at = time.time()
        proc.wait(10)
    finally:
        proc.kill()
    assert proc.returncode == -9
    damage = TlogReading()
    entries = list(read_tlog(tlog, damage))
    assert damage.clean, damage.summary()  # not even a torn last record
    assert len(entries) > 300
    assert killed_at - entries[-1].t_wall_usec / 1e6 < 0.5
    assert mavlogdump_count(tlog) == len(entries)  # pymavlink's own tool, as a separate program, agrees
    deadline = time.monotonic() + 3.0  # the emulated firmware does not outlive its ground station
    while any(Path(f"/proc/{c}").exists() for c in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(Path(f"/proc/{c}").exists() for c in children)
