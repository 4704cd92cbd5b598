"""The compiled replay plant (the diagnosis's simulate_batch) steps exactly as numpy does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rov_hil.model import batch_kernel, initial_state
from rov_hil.sim.manoeuvres import with_current

pytestmark = pytest.mark.skipif(
    not batch_kernel.available(), reason="numba not installed (a dependency: pip install numba)"
)


def _fleet(vehicle):
    fx = vehicle.effects
    return [
        vehicle,
        with_current(vehicle, 0.1, -0.05),
        dataclasses.replace(vehicle, effects=fx.with_effect("thruster_lag", {"time_constant_s": 0.4})),
        dataclasses.replace(vehicle, effects=fx.with_effect("thruster_gain", {"port": 0.7, "vertical": 1.2})),
        dataclasses.replace(vehicle, effects=fx.with_effect("reverse_thrust_ratio", {"ratio": 0.6})),
        dataclasses.replace(vehicle, mass_kg=vehicle.mass_kg * 1.1, damping_linear=(9.0,) + vehicle.damping_linear[1:]),
    ]


def _tethered(vehicle):
    return dataclasses.replace(
        vehicle,
        effects=vehicle.effects.with_effect("tether_drag", {"coefficient_N_s2_m3": 1.0, "anchor_north_m": -2.0}),
    )


def test_the_compiled_replay_plant_matches_numpy_step_for_step(vehicle):
    # simulate_batch (the diagnosis's replays) on the compiled plant: voltages -> thrust with
    # its lag -> RK4, per-vehicle parameters, current, reverse ratio and a start thrust.
    from rov_hil.model.simulator import simulate_batch

    fleet = _fleet(vehicle) + [_tethered(vehicle)]
    n = 3 * len(fleet)
    vehicles = [fleet[i % len(fleet)] for i in range(n)]
    rng = np.random.default_rng(11)
    x0 = np.tile(np.array(initial_state((0.0, 0.0, 2.0), (0.1, 0.0, 0.3)))[:, None], (1, n))
    x0[7:13] += rng.normal(0.0, 0.05, (6, n))
    volts = rng.choice([-12.0, -6.0, 0.0, 0.4, 12.0], size=(400, 3, n))
    thrust0 = rng.normal(0.0, 2.0, (3, n))
    a = simulate_batch(x0, volts, 0.02, vehicles, thrust0_N=thrust0, kernel="numpy")
    b = simulate_batch(x0, volts, 0.02, vehicles, thrust0_N=thrust0, kernel="compiled")
    assert a.shape == b.shape == (401, 13, n)
    assert np.allclose(a, b, rtol=0, atol=1e-10)
    assert np.abs(a[-1] - a[0]).max() > 0.1  # the vehicles moved: the comparison is not of rest states


def test_the_compiled_replay_plant_flies_every_extra_force_term_as_numpy(vehicle):
    # The generic effect the term search proposes: every state term of the catalogue (each
    # on some DOF) and the input terms (time, supply sag, relay levels), per-vehicle tables.
    from rov_hil.model.force_terms import DOFS, INPUT_TERMS, STATE_TERMS, TERMS
    from rov_hil.model.simulator import simulate_batch

    rng = np.random.default_rng(8)
    fleet = [vehicle]
    for _ in range(4):
        table = {
            f"{DOFS[rng.integers(6)]}.{TERMS[j].name}": float(rng.normal(0.0, 0.05)) for j in STATE_TERMS + INPUT_TERMS
        }
        fleet.append(dataclasses.replace(vehicle, effects=vehicle.effects.with_effect("extra_force", table)))
    n = 2 * len(fleet)
    vehicles = [fleet[i % len(fleet)] for i in range(n)]
    steps = 300
    x0 = np.tile(np.array(initial_state((0.0, 0.0, 2.0), (0.1, 0.05, 0.3)))[:, None], (1, n))
    x0[7:13] += rng.normal(0.0, 0.05, (6, n))
    volts = rng.choice([-12.0, 0.0, 12.0], size=(steps, 3, n))
    inputs = {
        "time_s": np.tile(0.02 * np.arange(steps)[:, None], (1, n)),
        "supply_sag_V": rng.uniform(0.0, 1.0, (steps, n)),
        **{f"relay_{t}": volts[:, k, :] / 12.0 for k, t in enumerate(("port", "starboard", "vertical"))},
    }
    a = simulate_batch(x0, volts, 0.02, vehicles, inputs=inputs, kernel="numpy")
    b = simulate_batch(x0, volts, 0.02, vehicles, inputs=inputs, kernel="compiled")
    assert np.allclose(a, b, rtol=0, atol=1e-10)
    plain = simulate_batch(x0, volts, 0.02, [vehicle] * n, kernel="compiled")
    assert np.abs(b[-1] - plain[-1])[:, 1:].max() > 1e-3  # the terms acted
