"""`hil run` records the 3D flight (.rrd) beside its .tlog on every path: headless, and the
console over a --hil BridgedLink; --no-rrd writes none. The same with the emulated board
(--sim-board) as with the emulated firmware (--sim)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from test_recording_hil_run import run_in_terminal
from test_recording_rrd import assert_poses_match

from rov_hil.console import rrd_check
from rov_hil.simboard.testing import require_toolchain


@pytest.mark.parametrize("source", ["--sim", "--sim-board"])
def test_a_headless_run_writes_an_rrd_whose_poses_match_its_tlog(tmp_path, source):
    if source == "--sim-board":
        require_toolchain()
    tlog = tmp_path / "logs" / "headless.tlog"
    tlog.parent.mkdir()  # --tlog never creates a folder (a mistyped one would go unnoticed)
    out = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "run", source, "--headless", "--duration", "2.5",
                          "--tlog", str(tlog)], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stderr
    rrd = tlog.with_suffix(".rrd")
    assert f"3D recording: {rrd}" in out.stdout
    ok, msg = rrd_check.verify(rrd)
    assert ok, msg
    assert_poses_match(rrd, tlog)


@pytest.mark.parametrize("source", ["--sim", "--sim-board"])
def test_a_console_run_over_the_hil_bridge_records_an_rrd_beside_its_tlog(tmp_path, source):
    if source == "--sim-board":
        require_toolchain()
    tlog = tmp_path / "logs" / "hil.tlog"
    tlog.parent.mkdir()  # --tlog never creates a folder (a mistyped one would go unnoticed)
    code, out = run_in_terminal(["run", source, "--hil", "--duration", "3", "--tlog", str(tlog)])
    assert code == 0, out[-2000:]
    rrd = tlog.with_suffix(".rrd")
    assert f"3D recording: {rrd}" in out
    ok, msg = rrd_check.verify(rrd)
    assert ok, msg
    assert_poses_match(rrd, tlog)
