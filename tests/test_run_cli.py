"""`hil run` as users run it: a separate process, real ptys, the emulated firmware."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from rov_hil.link.pty_pair import PtyPair, SimVehicle
from rov_hil.simboard.testing import require_toolchain


def hil(*args, timeout=60, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "run", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, stdin=subprocess.DEVNULL)


def mavlogdump_json(path: Path) -> list[dict]:
    tool = shutil.which("mavlogdump.py") or str(Path(sys.executable).parent / "mavlogdump.py")
    out = subprocess.run([sys.executable, tool, "--format", "json", "--show-source", str(path)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


@pytest.mark.parametrize("source", ["--sim", "--sim-board"])
def test_headless_sim_run_prints_status_lines_and_writes_a_two_way_tlog(tmp_path, source):
    if source == "--sim-board":
        require_toolchain()
    tlog = tmp_path / "run.tlog"
    out = hil(source, "--headless", "--duration", "3.5", "--tlog", str(tlog))
    assert out.returncode == 0, out.stderr
    status = [ln for ln in out.stdout.splitlines() if ln.startswith("t ")]
    assert len(status) >= 2
    last = status[-1]
    for part in ("disarmed MANUAL", "depth  1.00 m", "heading", "relays  0  0  0", "link: hb", "msg/s", "loss 0.0 %"):
        assert part in last, last
    assert f"records in {tlog}" in out.stdout
    # pymavlink's own tool, as a separate program, reads both directions back.
    records = mavlogdump_json(tlog)
    beats = {(r["meta"]["srcSystem"], r["data"]["type"]) for r in records if r["meta"]["type"] == "HEARTBEAT"}
    assert beats == {(255, 6), (1, 12)}
    assert any(r["meta"]["type"] == "ATTITUDE" for r in records)


def test_without_a_terminal_the_run_falls_back_to_status_lines(tmp_path):
    out = hil("--sim", "--duration", "2.2", "--tlog", str(tmp_path / "x.tlog"))
    assert out.returncode == 0, out.stderr
    assert any(ln.startswith("t ") and "link: hb" in ln for ln in out.stdout.splitlines())


def test_the_default_tlog_is_a_timestamped_file_under_logs(tmp_path):
    out = hil("--sim", "--headless", "--duration", "1.2", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    logs = list((tmp_path / "logs").glob("*.tlog"))
    assert len(logs) == 1 and len(logs[0].stem) == len("20261214-093000")
    assert logs[0].stat().st_size > 1000


def test_udp_out_forwards_the_submarine_heartbeat_to_another_process(tmp_path):
    listener = subprocess.Popen([sys.executable, "-c", textwrap.dedent("""
        import socket, sys, time
        from pymavlink.dialects.v20 import common as mavlink2
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0))
        print(s.getsockname()[1], flush=True); s.settimeout(0.2)
        mav = mavlink2.MAVLink(None); mav.robust_parsing = True
        end = time.monotonic() + 15
        while time.monotonic() < end:
            try:
                data, _ = s.recvfrom(65535)
            except socket.timeout:
                continue
            for m in mav.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT":
                    print(m.type, m.autopilot, m.get_srcSystem(), flush=True); sys.exit(0)
        sys.exit(1)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        port = listener.stdout.readline().strip()
        out = hil("--sim", "--headless", "--duration", "2.5", "--tlog", str(tmp_path / "u.tlog"),
                  "--udp-out", f"127.0.0.1:{port}")
        heard = listener.stdout.readline().split()
        listener.wait(15)
    finally:
        listener.kill()
    assert out.returncode == 0, out.stderr
    assert f"forwarding to udp 127.0.0.1:{port}" in out.stdout
    assert heard == ["12", "3", "1"]  # submarine, ArduPilot's conventions (ROV-LINK.md), system 1


@pytest.mark.parametrize("source", ["--sim", "--sim-board"])
def test_hil_run_feeds_the_board_hil_sensor_and_reports_the_models_state(tmp_path, source):
    if source == "--sim-board":
        require_toolchain()
    out = hil(source, "--hil", "--headless", "--duration", "3.2", "--tlog", str(tmp_path / "h.tlog"))
    assert out.returncode == 0, out.stderr
    last = [ln for ln in out.stdout.splitlines() if ln.startswith("t ")][-1]
    assert "hil model N 0.00 E 0.00 D 1.00 m" in last
    assert int(last.split(", ")[-1].split()[0]) > 100  # HIL_SENSOR sent at 50 Hz
    assert "depth  1.00 m" in last  # the board's depth comes from those HIL_SENSOR pressures


# --- errors: one line, `hil run: ...`, non-zero exit ---------------------------------------

def one_line_error(out: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("hil run: ")
    return lines[0]


def test_no_such_port_is_one_line_and_exit_2():
    out = hil("--port", "/dev/ttyACM_missing", "--headless")
    assert out.returncode == 2
    assert one_line_error(out).startswith("hil run: no such port /dev/ttyACM_missing")


def test_a_busy_port_is_one_line_and_exit_2():
    from rov_hil.link.serial_port import SerialPort

    with PtyPair() as pty, SerialPort(pty.path, 115200):
        out = hil("--port", pty.path, "--headless", "--duration", "1")
    assert out.returncode == 2
    assert "is busy: another program has it open" in one_line_error(out)


def test_a_port_with_nothing_on_the_other_end_gives_no_heartbeat_in_time(tmp_path):
    with PtyPair() as pty:
        t0 = time.monotonic()
        out = hil("--port", pty.path, "--headless", "--connect-timeout", "1.5", "--tlog", str(tmp_path / "n.tlog"))
        took = time.monotonic() - t0
    assert out.returncode == 2
    msg = one_line_error(out)
    assert msg.startswith(f"hil run: no heartbeat from a vehicle on {pty.path} within 1.5 s")
    assert "wrong board" in msg and "baud" in msg
    assert took < 10


def test_a_line_of_garbage_is_reported_as_a_probable_wrong_baud_rate(tmp_path):
    with PtyPair() as pty:
        stop = threading.Event()

        def noise():  # what a UART at the wrong rate hands the PC
            while not stop.is_set():
                pty.write_master(os.urandom(200))
                time.sleep(0.02)

        t = threading.Thread(target=noise)
        t.start()
        try:
            out = hil("--port", pty.path, "--headless", "--connect-timeout", "1.5", "--tlog", str(tmp_path / "g.tlog"))
        finally:
            stop.set()
            t.join()
    assert out.returncode == 2
    msg = one_line_error(out)
    assert "only unreadable data" in msg and "at 115200 baud" in msg and "wrong --baud?" in msg


def test_the_wrong_baud_against_the_emulated_board_is_reported_the_same_way(tmp_path):
    with SimVehicle(baud=115200) as sim:
        out = hil("--port", sim.path, "--baud", "57600", "--headless", "--connect-timeout", "2",
                  "--tlog", str(tmp_path / "b.tlog"))
    assert out.returncode == 2
    assert "only unreadable data" in one_line_error(out) and "57600" in out.stderr


@pytest.mark.parametrize("source", ["--sim", "--sim-board"])
def test_the_emulated_firmware_dying_mid_run_is_a_runtime_failure(tmp_path, source):
    if source == "--sim-board":
        require_toolchain()
    proc = subprocess.Popen([sys.executable, "-m", "rov_hil.cli.main", "run", source, "--headless", "--duration", "20",
                             "--tlog", str(tmp_path / "d.tlog")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, stdin=subprocess.DEVNULL)
    try:
        assert proc.stdout.readline().startswith("hil run: vehicle MANUAL disarmed")
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        assert len(children) == 1
        os.kill(int(children[0]), 9)
        _out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 1
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("hil run: "), err
    assert "emulated firmware exited" in lines[0] or "emulated board exited" in lines[0] or "lost the port" in lines[0]


@pytest.mark.parametrize("args, text", [
    (("--sim", "--duration", "0"), "argument --duration: must be more than 0"),
    (("--port", "/dev/null", "--speed", "3"), "--speed only applies to --sim"),
    (("--sim", "--eeprom", "x.bin"), "--eeprom only applies to --sim-board"),
    (("--sim", "--udp-out", "localhost:notaport"), "--udp-out wants HOST:PORT"),
])
def test_bad_options_are_one_line_and_exit_2(args, text):
    out = hil(*args)
    assert out.returncode == 2
    assert text in one_line_error(out)


def test_with_a_terminal_the_run_hands_the_open_link_to_the_console_hook(tmp_path):
    """rov_hil.console.app.run_console gets the open, connected link and the run's configuration
    (as keywords); its return is the exit code."""
    # `hil run` looks the entry point up on rov_hil.console.app when it hands over; the process
    # under test puts a stand-in there, then runs `hil run` as the script does, on a real pty.
    driver = textwrap.dedent("""
        import sys

        from rov_hil.cli.main import main
        from rov_hil.console import app

        def run_console(link, *, vehicle, recorder, gamepad, duration_s):
            frames = []
            for _ in range(50):
                frames += link.poll(0.02)
            h = link.health()
            print("CONSOLE", type(link).__name__, h.connected, len(frames) > 10, vehicle.name,
                  recorder is not None and recorder.path.name, gamepad is not None, duration_s, flush=True)
            return 7

        app.run_console = run_console
        sys.exit(main(sys.argv[1:]))
    """)
    master, slave = os.openpty()
    try:
        proc = subprocess.run(
            [sys.executable, "-c", driver, "run", "--sim", "--duration", "30", "--tlog", str(tmp_path / "c.tlog")],
            stdin=slave,
            stdout=slave,
            stderr=subprocess.PIPE,
            timeout=60,
            cwd=tmp_path,
        )
        os.close(slave)
        slave = -1
        out = b""
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
    finally:
        if slave >= 0:
            os.close(slave)
        os.close(master)
    assert proc.returncode == 7, proc.stderr
    assert b"CONSOLE VehicleLink True True AMC ROV-IV c.rrd True 30.0" in out
