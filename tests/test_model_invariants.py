"""Invariants of the 6-DOF model: energy, Coriolis power, rest."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.model import energy_J, initial_state, plant_params, rates, rk4_step

speeds = st.floats(-1.0, 1.0)
spins = st.floats(-1.5, 1.5)
angles = st.floats(-0.6, 0.6)


def _state(euler, nu):
    return initial_state((0.0, 0.0, 2.0), euler, nu)


@settings(max_examples=25, deadline=None)
@given(st.tuples(angles, angles, st.floats(-3.0, 3.0)), st.tuples(speeds, speeds, speeds, spins, spins, spins))
def test_energy_is_conserved_without_damping_input_or_current(undamped, euler, nu):
    p = plant_params(undamped)
    x = _state(euler, nu)
    e0 = energy_J(x, p)
    for _ in range(1000):  # 5 s at 200 Hz
        x = rk4_step(x, (0.0,) * 6, 0.005, p)
    scale = max(abs(e0), 0.01)
    assert abs(energy_J(x, p) - e0) / scale < 1e-5


@settings(max_examples=25, deadline=None)
@given(st.tuples(angles, angles, st.floats(-3.0, 3.0)), st.tuples(speeds, speeds, speeds, spins, spins, spins))
def test_damping_never_increases_energy(vehicle, euler, nu):
    p = plant_params(vehicle)
    x = _state(euler, nu)
    e_prev = energy_J(x, p)
    for _ in range(600):
        x = rk4_step(x, (0.0,) * 6, 0.005, p)
        e = energy_J(x, p)
        assert e <= e_prev + 1e-9
        e_prev = e


@settings(max_examples=50, deadline=None)
@given(st.tuples(speeds, speeds, speeds, spins, spins, spins))
def test_coriolis_and_centripetal_forces_do_no_work(undamped, nu):
    # With no damping, restoring or input, M nu_dot = -C(nu) nu, so nu . M nu_dot = -nu^T C nu.
    v = dataclasses.replace(undamped, cb_m=(0.0, 0.0, 0.0))
    p = plant_params(v)
    x = initial_state((0, 0, 1), (0.1, -0.2, 0.3), nu)
    xd = rates(x, (0.0,) * 6, p)
    inertia = (p.m1, p.m2, p.m3, p.j4, p.j5, p.j6)
    power = sum(n * m * a for n, m, a in zip(nu, inertia, xd[7:13]))
    assert abs(power) < 1e-12


def test_coriolis_power_check_would_catch_a_sign_error(undamped):
    # Guard for the test above: a flipped Munk term must show up as non-zero power.
    v = dataclasses.replace(undamped, cb_m=(0.0, 0.0, 0.0))
    p = plant_params(v)
    broken = dataclasses.replace(p, a1=p.a2, a2=p.a1)  # swaps the (a2 - a1) u v Munk moment sign
    nu = (0.5, 0.3, -0.2, 0.4, -0.3, 0.2)
    x = initial_state((0, 0, 1), (0, 0, 0), nu)
    xd = rates(x, (0.0,) * 6, broken)
    inertia = (p.m1, p.m2, p.m3, p.j4, p.j5, p.j6)
    assert abs(sum(n * m * a for n, m, a in zip(nu, inertia, xd[7:13]))) > 1e-3


def test_vehicle_at_rest_and_neutrally_buoyant_stays_put(vehicle):
    p = plant_params(vehicle)
    x = initial_state((1.0, 2.0, 3.0), (0.0, 0.0, 0.7))
    x0 = list(x)
    for _ in range(2000):
        x = rk4_step(x, (0.0,) * 6, 0.005, p)
    assert np.allclose(x, x0, atol=1e-12)


def test_quaternion_stays_unit_length_over_a_long_tumble(undamped):
    p = plant_params(undamped)
    x = initial_state((0, 0, 1), (0.3, 0.2, 0.1), (0.2, 0, 0, 3.0, -2.0, 1.0))
    for _ in range(5000):
        x = rk4_step(x, (0.0,) * 6, 0.005, p)
    assert math.isclose(sum(c * c for c in x[3:7]), 1.0, abs_tol=1e-12)
