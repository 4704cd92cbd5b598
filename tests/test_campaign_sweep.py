"""`hil campaign sweep`: every simulation once in results.parquet, the summary's plots, --resume."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

ENV = {**os.environ, "RERUN_ANALYTICS": "0"}


def campaign(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "campaign", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=ENV)


def spec_file(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "sweep.toml"
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def test_a_survey_sweep_against_current_gives_a_row_per_vehicle_and_the_success_rate(tmp_path):
    spec = spec_file(tmp_path, """
        [sweep]
        name = "cross current"
        manoeuvre = "survey"
        draw = "grid"
        vehicles_per_task = 3
        duration_s = 90

        [vary]
        "current.east_m_s" = { values = [0.0, 0.35] }
        "controller.heading_kp" = { values = [3.0, 5.0] }
        "effects.thruster_gain.port" = { values = [0.8, 1.0] }

        [mission]
        lanes = 2
        lane_length_m = 6

        [success]
        max_cross_track_m = 0.4
        """)
    out = tmp_path / "out"
    proc = campaign("sweep", spec, "--out", out, "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    assert "8 simulations in 3 tasks (0 failed)" in proc.stdout
    t = pq.read_table(out / "results.parquet").to_pydict()
    assert sorted(t["index"]) == list(range(8))
    for col in ("current.east_m_s", "controller.heading_kp", "cross_track_rmse_m", "survey_time_s", "success"):
        assert len(t[col]) == 8
    strong = np.array(t["current.east_m_s"]) > 0.3
    xte = np.array(t["max_cross_track_m"])
    assert xte[strong].min() > xte[~strong].max()  # a 0.35 m/s cross current drives it off its lanes
    assert all(np.array(t["success"])[~strong])
    md = (out / "summary.md").read_text()
    assert "Success rate" in md and "success_vs_current.png" in md
    for png in ("success_vs_current.png", "sweep_current_east_m_s.png", "sweep_controller_heading_kp.png"):
        assert (out / png).stat().st_size > 5000


def test_a_programme_sweep_resumes_only_what_is_missing(tmp_path):
    spec = spec_file(tmp_path, """
        [sweep]
        programme = "prbs"
        duration_s = 12
        draw = "random"
        samples = 30
        vehicles_per_task = 10
        seed = 4

        [vary]
        "vehicle.mass_kg" = { min = 13.5, max = 17.0 }
        "effects.thruster_gain.starboard" = { min = 0.6, max = 1.2 }
        """)
    out = tmp_path / "out"
    first = campaign("sweep", spec, "--out", out, "--workers", "1")
    assert first.returncode == 0, first.stderr
    before = pq.read_table(out / "results.parquet").to_pydict()
    assert sorted(before["index"]) == list(range(30))
    # seeds differ per simulation: the prbs programmes differ, so the tracks do
    assert len(set(np.round(before["distance_m"], 6))) == 30
    # lose one task's part (as if the run had stopped before it finished)
    (out / "parts" / "t000001.parquet").unlink()
    (out / ".campaign" / "done" / "t000001.json").unlink()
    again = campaign("sweep", spec, "--out", out, "--workers", "1", "--resume")
    assert again.returncode == 0, again.stderr
    assert "resuming: 2 of 3 tasks already done" in again.stderr
    assert "10 vehicle-minutes" not in again.stdout  # only the one task's 10 x 12 s = 2 minutes were run
    after = pq.read_table(out / "results.parquet").to_pydict()
    assert after["index"] == before["index"]
    assert np.allclose(after["distance_m"], before["distance_m"])  # the same samples, flown again alike
    rec = json.loads((out / ".campaign" / "done" / "t000001.json").read_text())
    assert rec["ok"] and rec["rows"] == 10
