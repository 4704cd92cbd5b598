"""The one change the diagnosis made in rov_hil/model: simulate_batch sets up each distinct vehicle
object once (a batch of segments x parameter sets repeats every vehicle many times)."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from rov_hil.model import initial_state, load_vehicle, simulate_batch


@pytest.fixture(scope="module")
def batch():
    base = load_vehicle()
    lagged = dataclasses.replace(base, effects=base.effects.with_effect("thruster_lag", {"time_constant_s": 0.3}))
    current = dataclasses.replace(base, effects=base.effects.with_effect("current", {"north_m_s": 0.2}))
    rng = np.random.default_rng(3)
    n = 12
    x0 = np.array([initial_state((0, 0, 2.0), (0.0, 0.0, rng.uniform(-3, 3))) for _ in range(n)]).T
    volts = rng.choice([-12.0, 0.0, 12.0], size=(150, 3, n))
    return base, lagged, current, x0, volts


def test_repeated_vehicle_objects_give_the_same_run_as_distinct_copies(batch):
    base, lagged, current, x0, volts = batch
    repeated = [base] * 4 + [lagged] * 4 + [current] * 4
    copies = [copy.deepcopy(v) for v in repeated]  # every column its own object: the old path
    a = simulate_batch(x0, volts, 0.02, repeated)
    b = simulate_batch(x0, volts, 0.02, copies)
    assert np.array_equal(a, b)


def test_each_column_keeps_its_own_vehicle_in_a_mixed_batch(batch):
    base, lagged, current, x0, volts = batch
    mixed = simulate_batch(x0, volts, 0.02, [base, lagged, current] * 4)
    for j, v in enumerate([base, lagged, current] * 4):
        alone = simulate_batch(x0[:, j:j + 1], volts[:, :, j:j + 1], 0.02, v)
        assert np.allclose(mixed[:, :, j], alone[:, :, 0], atol=1e-12)


def test_a_batch_still_refuses_mixed_thruster_layouts(batch):
    base, _, _, x0, volts = batch
    moved = dataclasses.replace(base, thrusters=(dataclasses.replace(base.thrusters[0], position_m=(0.0, -0.2, 0.0)),
                                                 *base.thrusters[1:]))
    with pytest.raises(ValueError, match="thruster layout"):
        simulate_batch(x0[:, :2], volts[:, :, :2], 0.02, [base, moved])
