"""`hil sim`: programmes and replays written as .tlog files that pymavlink's own tools read."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rov_hil.link.flightlog import read_flight
from rov_hil.model import Simulator, initial_state, load_vehicle
from rov_hil.model.programmes import programme


def hil(*args, check=True):
    proc = subprocess.run(
        [sys.executable, "-m", "rov_hil.cli.main", *map(str, args)], capture_output=True, text=True, timeout=300
    )
    if check and proc.returncode != 0:
        raise AssertionError(proc.stderr)
    return proc


def mavlogdump():
    exe = shutil.which("mavlogdump.py") or str(Path(sys.executable).parent / "mavlogdump.py")
    return [sys.executable, exe]


def test_sim_writes_a_tlog_with_the_rov_link_telemetry_plan(tmp_path):
    out = tmp_path / "straight.tlog"
    hil("sim", "--programme", "straight", "--duration", "10", "--out", out)
    dump = subprocess.run(
        [*mavlogdump(), "--types", "HEARTBEAT,ATTITUDE,SERVO_OUTPUT_RAW,SCALED_PRESSURE2", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = dump.stdout.splitlines()
    count = lambda name: sum(f" {name} " in line for line in lines)
    assert count("ATTITUDE") == pytest.approx(500, abs=2)  # 50 Hz
    assert count("SCALED_PRESSURE2") == pytest.approx(100, abs=2)  # 10 Hz
    assert 10 <= count("HEARTBEAT") <= 11  # 1 Hz
    assert "servo1_raw : 1900" in dump.stdout and "type : 12" in dump.stdout


def test_sim_flight_matches_the_model_it_was_flown_with(tmp_path):
    out = tmp_path / "steps.tlog"
    hil("sim", "--programme", "steps", "--duration", "30", "--no-noise", "--out", out)
    flight = read_flight(out)
    sim = Simulator(load_vehicle(), state=initial_state((0, 0, 1.0)))
    prog = programme("steps")
    while sim.t_s < 30.0 - 1e-9:
        sim.set_levels(prog.levels_at(sim.t_s))
        sim.step()
    assert flight.position is not None
    assert np.allclose(flight.position.values[-1, :3], sim.x[:3], atol=0.02)


def test_sim_csv_has_true_state_columns(tmp_path):
    out = tmp_path / "dive.csv"
    hil("sim", "--programme", "dive", "--duration", "5", "--out", out)
    header, *rows = out.read_text().splitlines()
    assert header.startswith("t_s,north_m,east_m,down_m")
    assert len(rows) == 251
    assert float(rows[-1].split(",")[3]) > 1.2  # dived from 1 m


def test_replay_starts_from_the_first_measured_state_and_follows_the_flight(tmp_path):
    flown = tmp_path / "flown.tlog"
    replayed = tmp_path / "replayed.tlog"
    hil("sim", "--programme", "steps", "--duration", "20", "--no-noise", "--out", flown)
    hil("sim", "--inputs", flown, "--out", replayed)
    a, b = read_flight(flown), read_flight(replayed)
    assert abs(len(a.attitude) - len(b.attitude)) <= 1
    assert np.allclose(a.position.values[-1, :3], b.position.values[-1, :3], atol=0.05)


def test_sim_refuses_a_bad_vehicle_file_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nname = 1\n")
    proc = hil("sim", "--vehicle", bad, "--out", tmp_path / "x.tlog", check=False)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and str(bad) in proc.stderr
    assert not (tmp_path / "x.tlog").exists()


def test_sim_refuses_an_unknown_programme(tmp_path):
    proc = hil("sim", "--programme", "loop", "--out", tmp_path / "x.tlog", check=False)
    assert proc.returncode == 2 and "unknown programme 'loop'" in proc.stderr
