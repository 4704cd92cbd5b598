"""`hil run --sim` in a terminal: the console flies and a .rrd lands beside the .tlog."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import sys
import termios
import time
from pathlib import Path

from test_recording_rrd import assert_poses_match

from rov_hil.console import rrd_check


def run_in_terminal(argv: list[str], timeout_s: float = 40.0) -> tuple[int, str]:
    pid, fd = pty.fork()
    if pid == 0:  # the child: hil with a terminal attached
        os.environ["TERM"] = "xterm-256color"
        try:
            os.execv(sys.executable, [sys.executable, "-m", "rov_hil.cli.main", *argv])
        finally:
            os._exit(127)
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 36, 120, 0, 0))
    out = b""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r, _, _ = select.select([fd], [], [], 0.1)
        if r:
            try:
                data = os.read(fd, 65536)
            except OSError:
                break
            if not data:
                break
            out += data
    else:
        os.kill(pid, 9)
    _, status = os.waitpid(pid, 0)
    os.close(fd)
    return os.waitstatus_to_exitcode(status), out.decode("utf-8", "replace")


def test_hil_run_with_a_terminal_records_an_rrd_beside_its_tlog(tmp_path: Path):
    tlog = tmp_path / "logs" / "run.tlog"
    tlog.parent.mkdir()  # --tlog never creates a folder (a mistyped one would go unnoticed)
    code, out = run_in_terminal(["run", "--sim", "--duration", "4", "--tlog", str(tlog)])
    assert code == 0, out[-2000:]
    rrd = tlog.with_suffix(".rrd")
    assert f"3D recording: {rrd}" in out
    ok, msg = rrd_check.verify(rrd)
    assert ok, msg
    assert_poses_match(rrd, tlog)
