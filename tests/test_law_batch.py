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
