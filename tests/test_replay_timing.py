"""Exact replay timing: the plant and relay clocks are integer microseconds, so a relay change
stamped t acts at exactly t + switch_delay_s, wherever t falls against the step grid and
however long the flight; a replay that starts between a command and its contacts starts with
the contacts where they were."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rov_hil.model import RelayBank, Simulator, initial_state, load_vehicle


def fly(vehicle, dt_s, changes, until_s=3.0):
    sim = Simulator(vehicle, dt_s=dt_s, state=initial_state((0, 0, 2)))
    todo = list(changes)
    while sim.t_s < until_s - 1e-9:
        while todo and todo[0][0] < sim.t_s + dt_s:
            at, levels = todo.pop(0)
            sim.set_levels(levels, at_s=at)
        sim.step()
    return np.array(sim.x)


@pytest.mark.parametrize("lag_s", [0.0, 0.3])
def test_a_change_between_steps_flies_as_a_fine_step_simulation_does(lag_s):
    v = load_vehicle()
    if lag_s:
        v = dataclasses.replace(v, effects=v.effects.with_effect("thruster_lag", {"time_constant_s": lag_s}))
    changes = [(1.0031, (1, 0, 1)), (2.2057, (0, 0, 0))]  # 3.1 ms and 0.7 ms past a 5 ms step
    coarse, fine = fly(v, 0.005, changes), fly(v, 0.0001, changes)
    late = fly(v, 0.005, [(1.005, (1, 0, 1)), (2.210, (0, 0, 0))])  # what a slip to the grid gives
    err = np.abs(coarse - fine).max()
    assert err < 2e-5
    assert np.abs(late - fine).max() > 20 * err


def test_after_an_hour_a_change_still_acts_exactly_one_switch_delay_later():
    bank = RelayBank(3, switch_delay_s=0.01)
    t = 0.0
    for _ in range(720_000):  # an hour of 5 ms steps, accumulated as a float clock would be
        t += 0.005
    bank.force(t, (1, 0, 0))
    assert bank.contacts(t + 0.00999) == (0, 0, 0)
    assert bank.contacts(round(t, 6) + 0.01) == (1, 0, 0)


def test_a_replay_starting_between_a_command_and_its_contacts_starts_with_the_contacts_where_they_were():
    bank = RelayBank(3, switch_delay_s=0.01)
    # Commanded forward at 9.996 s; the replay starts at 10.000 s: contacts still off until 10.006 s.
    bank.restore(contacts=(0, 0, 0), levels=(1, 1, 0), commanded_s=(9.996, 9.996, None))
    assert bank.levels == (1, 1, 0)
    assert bank.contacts(10.0) == (0, 0, 0)
    assert bank.contacts(10.0059) == (0, 0, 0)
    assert bank.contacts(10.006) == (1, 1, 0)


def test_hil_sim_replay_of_off_grid_relay_changes_matches_the_flight(tmp_path):
    """A flight whose relay changes are stamped between the 5 ms steps, replayed as `hil sim
    --inputs` does: the replay's track matches the flight's (the 5 ms slip of a float clock
    would leave it centimetres off)."""
    from rov_hil.link.flightlog import read_flight
    from rov_hil.sim.sensors import SensorNoise
    from rov_hil.sim.simflight import fly, replay

    v = load_vehicle()
    changes = [(0.5031, (1, 1, 0)), (4.0017, (1, -1, 1)), (6.5043, (0, 0, -1)), (9.0029, (-1, -1, 0))]
    original = tmp_path / "flight.tlog"
    fly(v, None, 12.0, original, noise=SensorNoise.ideal(), state0=initial_state((0, 0, 3.0)), level_changes=changes)
    flight = read_flight(original)
    lv = flight.servo.values
    moved = np.nonzero(np.any(lv[1:] != lv[:-1], axis=1))[0] + 1
    assert [round(float(t), 4) for t in flight.servo.t_s[moved]] == [c[0] for c in changes]  # stamped as commanded
    again = tmp_path / "replay.tlog"
    replay(v, flight, again)
    a, b = flight.position, read_flight(again).position
    common = np.intersect1d(np.round(a.t_s, 3), np.round(b.t_s, 3))
    pa = a.values[np.isin(np.round(a.t_s, 3), common), :3]
    pb = b.values[np.isin(np.round(b.t_s, 3), common), :3]
    assert len(common) > 100
    assert np.abs(pa - pb).max() < 2e-3  # the position sensor's resolution, not a slip


def test_a_replay_from_between_a_command_and_its_contacts_keeps_the_contacts_where_they_were(tmp_path):
    from rov_hil.link.flightlog import read_flight
    from rov_hil.sim.sensors import SensorNoise
    from rov_hil.sim.simflight import fly, replay_schedule

    v = load_vehicle()
    path = tmp_path / "f.tlog"
    fly(v, None, 3.0, path, noise=SensorNoise.ideal(), level_changes=[(1.0, (1, 0, 0)), (1.996, (1, 1, -1))])
    (contacts, levels, commanded), later = replay_schedule(read_flight(path), 2.0, v.switch_delay_s)
    assert levels == (1, 1, -1) and contacts == (1, 0, 0)
    assert commanded == [None, pytest.approx(1.996), pytest.approx(1.996)]
    assert later == []


def test_the_diagnosis_replay_grid_switches_at_exactly_stamp_plus_delay_late_in_a_long_flight():
    from rov_hil.diagnose.data import FlightData
    from rov_hil.diagnose.segments import voltage_grid

    v = load_vehicle()  # 10 ms switch delay, 2 V deadband, 12 V supply
    data = FlightData("<test>", {}, {}, np.array([0.0, 3600.003]), np.array([[0, 0, 0], [1, 0, 0]], float),
                      np.array([0.0]), np.array([12.0]), [(0.0, 4000.0)])
    # A segment that starts between the command (3600.003) and its contacts (3600.013).
    volts = voltage_grid(data, np.array([3600.005]), 3, 0.005, v)[:, 0, 0]
    assert volts[0] == 0.0  # [3600.005, 3600.010): contacts still open
    assert volts[1] == pytest.approx(2.0 + 0.4 * 10.0, abs=1e-9)  # closed for 2 of the 5 ms
    assert volts[2] == pytest.approx(12.0)
