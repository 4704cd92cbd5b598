"""One onboard law: a batch of N vehicles flies each vehicle as `hil sim --manoeuvre` flies it alone.

The batch (rov_hil.sim.batch) and the Simulator both fly rov_hil.law; the batch compiled, N
vehicles at a time, the Simulator one vehicle through the same functions. With the same
vehicle, current and seed, every vehicle of the batch must fly fly_manoeuvre's track to the
last bit, and report the same cross-track, hold errors and relay operations (the relay
counts exactly; the RMS figures to the rounding of their sums, which the batch accumulates as
it flies where fly_manoeuvre sums the recorded track with numpy).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rov_hil.sim.batch import fly_task
from rov_hil.sim.manoeuvres import fly_manoeuvre

CASES = [
    ("survey", 3, (0.0, 0.0)),
    ("survey", 5, (0.1, 0.2)),
    ("heading_hold", 5, (0.0, 0.0)),
    ("heading_hold", 2, (0.0, 0.15)),
    ("depth_hold", 3, (0.0, 0.0)),
    ("depth_hold", 7, (0.2, 0.0)),
]


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize(("task", "seed", "current"), CASES)
def test_every_vehicle_of_a_batch_flies_hil_sims_track_step_for_step(vehicle, task, seed, current):
    alone = fly_manoeuvre(task, vehicle, seed=seed, current_north_m_s=current[0], current_east_m_s=current[1])
    n = 3
    batch = fly_task(task, vehicle, seeds=[seed] * n, currents=[current] * n, record_track=True)

    for j in range(n):
        np.testing.assert_array_equal(batch.track[j], alone.track)
    for m in alone.metrics:
        got = batch.metric(m.name)
        assert all(_same(float(g), float(m.value)) for g in got), (m.name, got, m.value)
    assert all(w.ops == alone.wear.ops for w in batch.wear)
    assert all(w.seconds == alone.wear.seconds for w in batch.wear)


def test_a_vehicle_of_a_batch_keeps_its_own_noise_whatever_flies_beside_it(vehicle):
    mixed = fly_task("heading_hold", vehicle, seeds=[1, 2, 3])
    single = fly_task("heading_hold", vehicle, seeds=[2])
    for name, values in single.metrics.items():
        assert _same(float(mixed.metric(name)[1]), float(values[0])), name
    assert mixed.metric("heading RMSE")[0] != mixed.metric("heading RMSE")[1]


def test_the_survey_metrics_of_a_batch_do_not_depend_on_finished_vehicles_leaving_it(vehicle):
    # Without a track, finished vehicles leave the batch early; their metrics must not change.
    tracked = fly_task("survey", vehicle, seeds=[1, 4], record_track=True)
    early = fly_task("survey", vehicle, seeds=[1, 4])
    for name, values in tracked.metrics.items():
        assert all(_same(float(a), float(b)) for a, b in zip(values, early.metric(name))), name


def test_a_batch_refuses_what_it_cannot_fly(vehicle):
    with pytest.raises(ValueError, match="unknown task 'loop'"):
        fly_task("loop", vehicle, seeds=[0])
    with pytest.raises(ValueError, match="2 currents for 1 vehicles"):
        fly_task("survey", vehicle, seeds=[0], currents=[(0.0, 0.0)] * 2)


def test_a_one_point_campaign_sweep_reports_what_hil_sim_reports_for_its_vehicle_current_and_seed(tmp_path, vehicle):
    import os
    import subprocess
    import sys
    import textwrap

    import pyarrow.parquet as pq

    spec = tmp_path / "one.toml"
    spec.write_text(textwrap.dedent("""
        [sweep]
        manoeuvre = "survey"
        draw = "grid"
        seed = 2

        [vary]
        "current.east_m_s" = { values = [0.15] }
        """), encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "campaign", "sweep", str(spec), "--out",
                           str(tmp_path / "out"), "--workers", "1"], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "RERUN_ANALYTICS": "0"})
    assert proc.returncode == 0, proc.stderr
    row = {k: v[0] for k, v in pq.read_table(tmp_path / "out" / "results.parquet").to_pydict().items()}
    alone = fly_manoeuvre("survey", vehicle, seed=int(row["seed"]), current_east_m_s=0.15)
    assert row["cross_track_rmse_m"] == pytest.approx(alone.metric("cross-track RMSE"), rel=1e-12)
    assert row["max_cross_track_m"] == alone.metric("maximum cross-track error")
    assert row["depth_rmse_m"] == pytest.approx(alone.metric("depth RMSE"), rel=1e-12)
    assert row["survey_time_s"] == alone.metric("survey time")
    assert row["relay_switches_per_min"] == pytest.approx(alone.metric("relay switches"), rel=1e-12)


def test_without_numba_the_law_flies_the_same_numbers_as_plain_python(vehicle):
    # Where numba cannot be installed the same source runs as Python (slowly) and says so.
    import json
    import subprocess
    import sys

    code = ("import sys, json; sys.modules['numba'] = None\n"
            "from rov_hil.model import load_vehicle\n"
            "from rov_hil.sim.batch import fly_task\n"
            "r = fly_task('heading_hold', load_vehicle(), seeds=[4, 5], duration_s=3.0)\n"
            "print(json.dumps({k: [float(x) for x in v] for k, v in r.metrics.items()}))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "numba is not installed" in proc.stderr
    python = json.loads(proc.stdout)
    compiled = fly_task("heading_hold", vehicle, seeds=[4, 5], duration_s=3.0, kernel="compiled")
    for name, values in compiled.metrics.items():
        assert all(_same(a, float(b)) for a, b in zip(python[name], values)), name
