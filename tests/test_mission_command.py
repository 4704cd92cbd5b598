"""`hil mission`: write a survey file, check it, upload it to the emulated firmware over a pty."""

from __future__ import annotations

import subprocess
import sys

from rov_hil.link.pty_pair import SimVehicle


def hil(*args):
    return subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "mission", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_lawnmower_file_is_written_checked_and_uploaded(tmp_path):
    path = tmp_path / "survey.toml"
    made = hil("lawnmower", "--lanes", "3", "--lane-length", "6", "--out", path)
    assert made.returncode == 0, made.stderr
    shown = hil("show", path)
    assert shown.returncode == 0 and "6 waypoints" in shown.stdout
    with SimVehicle(speed=5.0) as sim:
        up = hil("upload", path, "--port", sim.path)
    assert up.returncode == 0, up.stderr
    assert "uploaded 6 waypoints (7 items)" in up.stdout


def test_broken_mission_file_is_one_line_and_nothing_is_sent(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[[waypoint]]\nnorth_m = 0\neast_m = 0\ndepth_m = 1\n")
    res = hil("upload", path, "--port", "/dev/nonexistent")
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "at least two [[waypoint]]" in res.stderr
