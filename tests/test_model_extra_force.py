"""[effects.extra_force]: a generic force of named terms that a diagnosis may write, validated
in the vehicle file, flown the same by the one-vehicle simulator, the batch and `hil sim`."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from rov_hil.link.flightlog import read_flight
from rov_hil.model import Simulator, default_vehicle_path, initial_state, load_vehicle, simulate_batch
from rov_hil.model.effects import nest_extra_force
from rov_hil.model.force_terms import TERMS, words
from rov_hil.model.vehicle import VehicleFileError

TABLE = {"sway.sin_roll": -0.3, "heave.depth_m": 0.5, "yaw.u_abs_u": 0.4, "pitch.relay_vertical": 0.2,
         "surge.time_s": 0.01}


def with_extra(table=TABLE):
    v = load_vehicle()
    return dataclasses.replace(v, effects=v.effects.with_effect("extra_force", table))


def vehicle_text(table) -> str:
    text = default_vehicle_path().read_text()
    for dof, terms in nest_extra_force(table).items():
        text += f"\n[effects.extra_force.{dof}]\n" + "".join(f"{k} = {v!r}\n" for k, v in terms.items())
    return text


def test_the_vehicle_file_round_trips_the_terms(tmp_path):
    path = tmp_path / "v.toml"
    path.write_text(vehicle_text(TABLE))
    v = load_vehicle(path)
    assert dict(v.effects.values["extra_force"]) == TABLE
    assert v.effects.active() == ("extra_force",)
    assert words({"sway.sin_roll": -0.3, "sway.v_m_s": 0.8}) == [
        "sway force = -0.3 N x sin(roll) + 0.8 N per m/s x v"]


@pytest.mark.parametrize("bad, message", [
    ("[effects.extra_force.swy]\nsin_roll = 1\n", "unknown degree of freedom 'swy'.*did you mean 'sway'"),
    ("[effects.extra_force.sway]\nsin_rol = 1\n", "unknown term 'sin_rol'.*did you mean 'sin_roll'"),
    ("[effects.extra_force.sway]\nsin_roll = 'a'\n", "must be a number"),
    ("[effects.extra_force.sway]\nsin_roll = 1e9\n", "within"),
    ("[effects.extra_force]\nsway = 3\n", "must be a table"),
])
def test_a_bad_term_table_is_one_line_naming_the_key_and_file(tmp_path, bad, message):
    path = tmp_path / "bad.toml"
    path.write_text(default_vehicle_path().read_text() + "\n" + bad)
    with pytest.raises(VehicleFileError, match=message) as err:
        load_vehicle(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_every_term_flies_the_same_in_the_simulator_and_the_batch():
    # The state and input terms (the product terms take their values from the caller: next test).
    veh = with_extra({f"{dof}.{t.name}": 0.05 for dof in ("surge", "yaw") for t in TERMS if t.kind != "product"})
    sim = Simulator(veh, state=initial_state((0, 0, 2.0), (0.1, 0.05, 0.3)))
    sim.set_levels((1, -1, 1))
    steps = 400
    sim.run(steps * sim.dt_s)
    x0 = np.array(initial_state((0, 0, 2.0), (0.1, 0.05, 0.3)))[:, None]
    delay = int(round(veh.switch_delay_s / sim.dt_s))
    on = np.r_[np.zeros(delay), np.ones(steps - delay)][:, None]
    volts = np.concatenate([on, -on, on], axis=1)[:, :, None] * veh.supply_V
    inputs = {"time_s": sim.dt_s * np.arange(steps)[:, None], "supply_sag_V": np.zeros((steps, 1)),
              "relay_port": on, "relay_starboard": -on, "relay_vertical": on}
    batch = simulate_batch(x0, volts, sim.dt_s, veh, inputs=inputs)
    assert np.allclose(batch[-1, :, 0], sim.x, atol=1e-9)
    with pytest.raises(ValueError, match="needs inputs"):
        simulate_batch(x0, volts, sim.dt_s, veh)


def test_the_product_terms_fly_the_same_in_the_batch_given_the_simulators_values():
    # Speed products and a swell: Simulator evaluates them from its state at each step's
    # start; simulate_batch, given those values, flies the same track.
    from rov_hil.model.force_terms import PRODUCT_TERMS, along_speeds, product_term_values
    from rov_hil.model.simulator import water_velocity
    from rov_hil.model.thrusters import allocation_matrix

    table = {f"{dof}.{TERMS[j].name}": -0.4 for dof in ("surge", "heave", "yaw") for j in PRODUCT_TERMS}
    veh = with_extra(table | {"swell.period_s": 2.5, "swell.decay_m": 1.5})
    sim = Simulator(veh, state=initial_state((0, 0, 1.0), (0.1, 0.05, 0.3)))
    sim.set_levels((1, -1, 1))
    steps = 400
    alloc = allocation_matrix(veh)
    delay = int(round(veh.switch_delay_s / sim.dt_s))
    on = np.r_[np.zeros(delay), np.ones(steps - delay)]
    levels = [on, -on, on]
    values: dict[str, list[float]] = {TERMS[j].name: [] for j in PRODUCT_TERMS}
    for i in range(steps):
        x = sim.x
        step = product_term_values([lv[i] for lv in levels], along_speeds(alloc, water_velocity(x, sim.params)),
                                   i * sim.dt_s, x[2], (2.5, 1.5))
        for j, v in step.items():
            values[TERMS[j].name].append(float(v))
        sim.step()
    x0 = np.array(initial_state((0, 0, 1.0), (0.1, 0.05, 0.3)))[:, None]
    volts = np.stack(levels, axis=1)[:, :, None] * veh.supply_V
    inputs = {"time_s": sim.dt_s * np.arange(steps)[:, None], "supply_sag_V": np.zeros((steps, 1)),
              **{f"relay_{t}": lv[:, None] for t, lv in zip(("port", "starboard", "vertical"), levels)},
              **{k: np.array(v)[:, None] for k, v in values.items()}}
    batch = simulate_batch(x0, volts, sim.dt_s, veh, inputs=inputs)
    assert np.allclose(batch[-1, :, 0], sim.x, atol=1e-9)
    plain = simulate_batch(x0, volts, sim.dt_s, load_vehicle())
    assert np.abs(batch[-1] - plain[-1]).max() > 1e-2  # the terms acted
    with pytest.raises(ValueError, match="needs inputs"):
        simulate_batch(x0, volts, sim.dt_s, veh, inputs={k: a for k, a in inputs.items() if k != "swell_sin"})


def test_a_swell_is_worded_as_one_wave_and_needs_its_period_and_decay(tmp_path):
    table = {"heave.swell_sin": 0.8, "heave.swell_cos": 0.0, "swell.period_s": 3.0, "swell.decay_m": 0.6}
    assert words(table) == ["heave force = 0.8 N x sin(2 pi t / 3 s) x exp(-depth / 0.6 m)"]
    path = tmp_path / "v.toml"
    path.write_text(vehicle_text(table))
    assert dict(load_vehicle(path).effects.values["extra_force"]) == table
    path.write_text(vehicle_text({"heave.swell_sin": 0.8}))
    with pytest.raises(VehicleFileError, match=r"needs \[effects.extra_force.swell\] with period_s and decay_m"):
        load_vehicle(path)
    path.write_text(vehicle_text(table | {"swell.period_s": -1.0}))
    with pytest.raises(VehicleFileError, match=r"'period_s' in \[effects.extra_force.swell\] must be in"):
        load_vehicle(path)


def test_a_depth_term_changes_the_dive_and_nothing_else_does_without_it():
    plain = Simulator(load_vehicle(), state=initial_state((0, 0, 2.0)))
    heavy = Simulator(with_extra({"heave.depth_m": 1.0}), state=initial_state((0, 0, 2.0)))
    for s in (plain, heavy):
        s.run(5.0)
    # 1 N/m at 2 m: 2 N more downward force than the vehicle file's trim; it sinks faster.
    assert heavy.x[2] > plain.x[2] + 0.05


def test_hil_sim_flies_a_vehicle_file_with_an_extra_force(tmp_path):
    path = tmp_path / "v.toml"
    path.write_text(vehicle_text({"heave.constant": 3.0}))
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    for name, vehicle in (("plain", default_vehicle_path()), ("extra", path)):
        subprocess.run(
            [
                sys.executable,
                "-m",
                "rov_hil.cli.main",
                "sim",
                "--vehicle",
                str(vehicle),
                "--programme",
                "straight",
                "--duration",
                "8",
                "--seed",
                "1",
                "--no-noise",
                "--out",
                str(tmp_path / f"{name}.tlog"),
            ],
            check=True,
            capture_output=True,
            env=env,
            timeout=120,
        )
    plain, extra = (read_flight(tmp_path / f"{n}.tlog").depth for n in ("plain", "extra"))
    assert extra.values[-1, 0] > plain.values[-1, 0] + 0.1  # 3 N down: it sinks
