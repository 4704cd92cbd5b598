"""Physics checks of the model against hand calculation (docs/MODEL.md)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rov_hil.model import (
    Simulator,
    euler_from_quaternion,
    initial_state,
    plant_params,
    rk4_step,
    simulate_batch,
    simulate_reference,
)
from rov_hil.model.effects import Effects

FULL_THRUST_N = 0.373 * (12.0 - 2.0)  # k (V_supply - V0)


def _fly(vehicle, levels, seconds, state=None):
    sim = Simulator(vehicle, state=state or initial_state((0, 0, 2.0)))
    sim.set_levels(levels)
    sim.run(seconds)
    return sim


def test_steady_surge_speed_matches_thrust_drag_balance(vehicle):
    xu, xuu = vehicle.damping_linear[0], vehicle.damping_quadratic[0]
    expected = (-xu + math.sqrt(xu * xu + 4 * xuu * 2 * FULL_THRUST_N)) / (2 * xuu)
    sim = _fly(vehicle, (1, 1, 0), 60.0)
    assert expected == pytest.approx(0.78, abs=0.01)  # MODEL.md's figure
    assert sim.x[7] == pytest.approx(expected, rel=1e-4)


def test_steady_yaw_rate_with_opposed_thrusters_matches_moment_balance(vehicle):
    n_moment = 0.09 * 2 * FULL_THRUST_N
    nr, nrr = vehicle.damping_linear[5], vehicle.damping_quadratic[5]
    expected = (-nr + math.sqrt(nr * nr + 4 * nrr * n_moment)) / (2 * nrr)
    sim = _fly(vehicle, (1, -1, 0), 30.0)
    assert sim.x[12] == pytest.approx(expected, rel=1e-3)
    assert abs(sim.x[7]) < 1e-6  # pure rotation, no surge


def test_port_thruster_alone_turns_vehicle_to_starboard(vehicle):
    sim = _fly(vehicle, (1, 0, 0), 1.5)
    _, _, yaw = euler_from_quaternion(*sim.x[3:7])
    assert sim.x[12] > 0.1  # yaw rate positive: clockwise seen from above
    assert yaw > 0.3
    assert sim.x[1] > 0.0  # drifts east (starboard of north)


def test_starboard_thruster_alone_turns_vehicle_to_port(vehicle):
    sim = _fly(vehicle, (0, 1, 0), 5.0)
    assert sim.x[12] < -0.1


def test_positive_vertical_thrust_dives(vehicle):
    sim = _fly(vehicle, (0, 0, 1), 5.0)
    assert sim.x[2] > 2.5 and sim.x[9] > 0.1


def test_small_angle_roll_period_matches_metacentric_formula(undamped):
    ix_total = undamped.inertia_kg_m2[0] + undamped.added_mass[3]
    bg = -undamped.cb_m[2]
    expected = 2 * math.pi * math.sqrt(ix_total / (undamped.buoyancy_N * bg))
    p = plant_params(undamped)
    x = initial_state((0, 0, 2), (math.radians(2.0), 0, 0))
    dt, t, crossings, prev = 0.001, 0.0, [], None
    while t < 3.5 * expected:
        roll = euler_from_quaternion(*x[3:7])[0]
        if prev is not None and prev < 0 <= roll:
            crossings.append(t)
        prev = roll
        x = rk4_step(x, (0.0,) * 6, dt, p)
        t += dt
    assert len(crossings) >= 2
    assert crossings[1] - crossings[0] == pytest.approx(expected, rel=2e-3)


def test_rk4_matches_solve_ivp_on_a_60_second_manoeuvre(vehicle):
    p = plant_params(vehicle)
    a = np.array
    schedule = [(0.0, a([7.46, 0, 0, 0, 0, 0])), (15.0, a([3.73, 0, 3.73, 0, 0, 0.3357])),
                (30.0, a([0, 0, -3.73, 0, 0, -0.6714])), (45.0, a([-3.73, 0, 0, 0, 0, 0]))]

    def tau_of_t(t):
        return [tau for start, tau in schedule if start <= t][-1]

    x0 = initial_state((0, 0, 2), (0.05, -0.03, 0.2))
    t_ref, x_ref = simulate_reference(np.array(x0), tau_of_t, 60.0, p, t_eval=np.array([60.0]),
                                      breakpoints=[s for s, _ in schedule])
    x, dt = list(x0), 0.005
    for i in range(12000):
        x = rk4_step(x, list(tau_of_t(i * dt)), dt, p)
    assert np.max(np.abs(np.array(x[:3]) - x_ref[:3, -1])) < 1e-5
    assert np.max(np.abs(np.array(x[7:]) - x_ref[7:, -1])) < 1e-6


def test_batch_of_vehicles_equals_single_vehicle_runs(vehicle):
    rng = np.random.default_rng(3)
    n, steps = 5, 400
    x0 = np.array([initial_state((0, 0, 2), rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.3, 0.3, 6)) for _ in range(n)]).T
    levels = rng.integers(-1, 2, size=(steps, 3, n))
    out = simulate_batch(x0, levels * vehicle.supply_V, 0.005, vehicle)
    for j in range(n):
        sim = Simulator(vehicle, state=list(x0[:, j]))
        sim.relays.switch_delay_s = 0.0  # the batch takes contact voltages directly
        for i in range(steps):
            sim.set_levels(tuple(int(c) for c in levels[i, :, j]))
            sim.step()
        assert np.allclose(out[-1, :, j], sim.x, atol=1e-11)


def test_batch_of_parameter_sets_equals_each_set_alone(vehicle):
    variants = [dataclasses.replace(vehicle, effects=Effects({"current": {"north_m_s": c}})) for c in (0.0, 0.1, -0.2)]
    x0 = np.array([initial_state((0, 0, 2))] * 3).T
    volts = np.full((300, 3, 3), 12.0)
    batch = simulate_batch(x0, volts, 0.005, variants)
    for j, v in enumerate(variants):
        alone = simulate_batch(x0[:, j : j + 1], volts[:, :, j : j + 1], 0.005, v)
        assert np.allclose(batch[:, :, j], alone[:, :, 0], atol=1e-12)


def test_pitching_through_90_degrees_produces_no_nan(vehicle):
    sim = Simulator(vehicle, state=initial_state((0, 0, 2)))
    sim.tau_disturbance = (0, 0, 0, 0, 3.0, 0)  # a strong nose-up moment: loops the vehicle
    pitches = []
    for _ in range(4000):
        sim.step()
        pitches.append(sim.snapshot().euler_rad[1])
        assert all(math.isfinite(c) for c in sim.x)
    assert max(pitches) > math.radians(89.0)


def test_current_carries_an_idle_vehicle_at_the_current_speed(vehicle):
    drift = dataclasses.replace(vehicle, effects=Effects({"current": {"north_m_s": 0.2, "east_m_s": -0.1}}))
    sim = _fly(drift, (0, 0, 0), 60.0)
    assert sim.snapshot().velocity_ned_m_s[0] == pytest.approx(0.2, abs=2e-3)
    assert sim.snapshot().velocity_ned_m_s[1] == pytest.approx(-0.1, abs=2e-3)


def test_positive_net_buoyancy_floats_the_vehicle_up(vehicle):
    floaty = dataclasses.replace(vehicle, effects=Effects({"buoyancy_offset": {"net_buoyancy_N": 0.5}}))
    sim = _fly(floaty, (0, 0, 0), 10.0)
    assert sim.x[2] < 2.0 - 0.5


def test_thrust_law_has_a_2_volt_deadband_and_0_373_newton_per_volt(vehicle):
    from rov_hil.model import thrust_law

    law = thrust_law(vehicle)
    assert law.thrust_N([1.9, 2.0, 12.0]) == [0.0, 0.0, pytest.approx(3.73)]
    assert law.thrust_N([-12.0])[0] == pytest.approx(-3.73)


def test_thruster_lag_slows_the_thrust_rise(vehicle):
    laggy = dataclasses.replace(vehicle, effects=Effects({"thruster_lag": {"time_constant_s": 0.5}}))
    sim = _fly(laggy, (1, 1, 0), 0.5)
    assert sim.thrust_N[0] == pytest.approx(FULL_THRUST_N * (1 - math.exp(-0.49 / 0.5)), rel=0.03)


def test_thrust_lag_is_the_same_lag_at_any_step_size(vehicle):
    # The force of a step is the lag's mean over it: a 5 ms plant flies as a 0.5 ms one.
    # (Using the end-of-step value led the true lag by half a step: 0.3 % more surge speed.)
    laggy = dataclasses.replace(vehicle, effects=Effects({"thruster_lag": {"time_constant_s": 0.3}}))
    speeds = []
    for dt_s in (0.005, 0.0005):
        sim = Simulator(laggy, dt_s=dt_s, state=initial_state((0, 0, 2.0)))
        sim.set_levels((1, 1, 0))
        sim.run(0.6)
        speeds.append(sim.x[7])
    assert speeds[0] == pytest.approx(speeds[1], rel=2e-4)


def test_batch_simulator_applies_the_lag_as_the_single_vehicle_simulator(vehicle):
    laggy = dataclasses.replace(vehicle, effects=Effects({"thruster_lag": {"time_constant_s": 0.3}}))
    sim = Simulator(laggy, state=initial_state((0, 0, 2.0)))
    sim.set_levels((1, -1, 1))
    x0 = np.array(sim.x)[:, None]
    volts = []
    for _ in range(120):  # the voltages the relay contacts (with their delay) really gave
        volts.append([c * sim.supply_V for c in sim.relays.contacts(sim.t_s)])
        sim.step()
    batch = simulate_batch(x0, np.array(volts)[:, :, None], sim.dt_s, [laggy])
    np.testing.assert_allclose(batch[-1, :, 0], sim.x, rtol=1e-9, atol=1e-12)
