"""`python -m rov_hil.firmware_sim` as a program: a device path works like the pty master, and bad
options are one line with exit code 2."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from rov_hil.link.frame_codec import Codec, FrameParser
from rov_hil.link.pty_pair import PtyPair
from rov_hil.telemetry import Heartbeat


def test_the_firmware_speaks_on_a_device_path_and_stops_after_its_duration():
    with PtyPair() as pty:
        proc = subprocess.Popen([sys.executable, "-m", "rov_hil.firmware_sim", "--port", pty.path, "--speed", "5",
                                 "--duration", "1.5"], stderr=subprocess.PIPE, text=True)
        parser = FrameParser(Codec(0, 0))
        beats = []
        end = time.monotonic() + 2.5
        while time.monotonic() < end and proc.poll() is None:
            beats += [f for f in parser.feed(pty.read_master()) if isinstance(f.record, Heartbeat)]
            time.sleep(0.01)
        proc.wait(10)
    assert proc.returncode == 0
    assert len(beats) >= 4 and all(b.record.type == 12 and b.src_system == 1 for b in beats)
    assert "5.0x" in proc.stderr.read()


@pytest.mark.parametrize("args, message", [
    (["--port", "/dev/ttyACM_missing"], "firmware_sim: no such port /dev/ttyACM_missing"),
    (["--port", "fd:0", "--param", "NO_SUCH=1"], "firmware_sim: --param unknown parameter NO_SUCH"),
    (["--port", "fd:0", "--param", "FS_GCS_TIMEOUT=nan"], "firmware_sim: --param FS_GCS_TIMEOUT=nan refused"),
    (["--port", "fd:0", "--speed", "0"], "firmware_sim: --speed must be positive"),
])
def test_bad_firmware_options_are_one_line_and_exit_2(args, message):
    out = subprocess.run(
        [sys.executable, "-m", "rov_hil.firmware_sim", *args],
        capture_output=True,
        text=True,
        timeout=30,
        stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), out.stderr
