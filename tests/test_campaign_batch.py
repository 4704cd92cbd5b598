"""The batch flights a sweep task runs are the single-vehicle model, relays and autopilot, N at once."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.campaign.batch_flight import fly_programme_batch, fly_survey_batch
from rov_hil.control.autopilot import Autopilot, AutopilotParams, NavState, PilotInput
from rov_hil.control.mission import lawnmower, survey_errors
from rov_hil.model import Simulator, initial_state
from rov_hil.model.batch_chain import RelayBankBatch
from rov_hil.model.programmes import programme
from rov_hil.model.relays import RelayBank
from rov_hil.sim.manoeuvres import with_current


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.02, 0.2), st.floats(0.001, 0.015))
def test_the_batch_relay_bank_switches_exactly_as_the_relay_bank(seed, dwell, delay):
    delay = min(delay, 0.5 * dwell)
    rng = np.random.default_rng(seed)
    n, dt = 5, 0.005
    banks = [RelayBank(3, min_dwell_s=dwell, switch_delay_s=delay) for _ in range(n)]
    batch = RelayBankBatch(3, n, min_dwell_s=dwell, switch_delay_s=delay)
    demands = rng.uniform(-1.3, 1.3, (3, n))
    for i in range(600):
        t = i * dt
        if i % 17 == 0:
            demands = np.where(rng.random((3, n)) < 0.4, rng.uniform(-1.3, 1.3, (3, n)), demands)
        levels, contacts = batch.command(t, demands), batch.contacts(t)
        for j, bank in enumerate(banks):
            assert tuple(levels[:, j].astype(int)) == bank.command(t, list(demands[:, j]))
            assert tuple(contacts[:, j].astype(int)) == bank.contacts(t)
    assert batch.switches.sum() == sum(b.switch_count for b in banks)


def test_a_programme_in_the_batch_flies_the_track_of_one_simulator(vehicle):
    """Per vehicle, the batch chain (forced levels -> delayed contacts -> thrust, lag -> RK4)
    is Simulator.step; two different vehicles side by side stay independent."""
    lagged = dataclasses.replace(vehicle, effects=vehicle.effects.with_effect("thruster_lag", {"time_constant_s": 0.3}))
    drifting = with_current(vehicle, 0.05, -0.1)
    prog = programme("prbs", seed=4)
    res = fly_programme_batch([lagged, drifting], [prog, prog], 20.0)
    for k, v in enumerate((lagged, drifting)):
        sim = Simulator(v, state=initial_state((0.0, 0.0, 1.0)))
        for _ in range(int(round(20.0 / sim.dt_s))):
            sim.set_levels(prog.levels_at(sim.t_s))
            sim.step()
        north, east, down = sim.x[:3]
        assert abs(res.final_north_m[k] - north) < 1e-9 and abs(res.final_east_m[k] - east) < 1e-9
        assert abs(res.final_depth_m[k] - down) < 1e-9


def _one_survey_through_the_autopilot(vehicle, params: AutopilotParams, mission, duration_s=150.0):
    """One vehicle: Simulator + RelayBank (time-proportioning) + the real Autopilot in AUTO,
    fed the true state at 50 Hz as the batch is (its depth rate filtered as the board does)."""
    sim = Simulator(vehicle, state=initial_state((0.0, 0.0, 1.0)))
    sim.relays = RelayBank(3, min_dwell_s=vehicle.min_dwell_s, switch_delay_s=vehicle.switch_delay_s)
    ap = Autopilot(params)
    ap.set_mission(mission)
    track, depth_prev, depth_rate = [], 1.0, 0.0
    every = int(round(0.02 / sim.dt_s))
    for i in range(int(round(duration_s / sim.dt_s))):
        if i % every == 0:
            s = sim.snapshot()
            down = s.position_ned_m[2]
            if i:
                depth_rate += min(1.0, 0.02 / 0.3) * ((down - depth_prev) / 0.02 - depth_rate)
            depth_prev = down
            nav = NavState(sim.t_s, down, depth_rate, s.euler_rad[2], s.nu[5], s.position_ned_m[0],
                           s.position_ned_m[1], s.velocity_ned_m_s[0], s.velocity_ned_m_s[1])
            sim.set_demands(ap.update("AUTO", nav, PilotInput()))
            track.append((sim.t_s, *s.position_ned_m, s.euler_rad[2]))
            if ap.guidance.finished:
                break
        sim.step()
    xte, depth_err, end_t = survey_errors(np.array(track), mission)
    return float(np.sqrt(np.mean(xte ** 2))), float(np.sqrt(np.mean(depth_err ** 2))), float(end_t[-1]), \
        ap.guidance.finished


def test_the_batch_survey_flies_like_the_onboard_autopilot(vehicle):
    """The autopilot's AUTO laws on the PD steering path (the one the batch writes on
    arrays) with the time-proportioning relays, one vehicle at a time, against the batch."""
    params = AutopilotParams(**({"steer_timed": 0.0} if hasattr(AutopilotParams, "steer_timed") else {}))
    mission = lawnmower(lanes=2, lane_length_m=8.0, lane_spacing_m=2.0, depth_m=1.5, speed_m_s=0.45)
    drifting = with_current(vehicle, 0.0, 0.1)
    rmse, depth_rmse, done_t, finished = _one_survey_through_the_autopilot(drifting, params, mission)
    batch = fly_survey_batch([drifting, vehicle], [params, params], mission, duration_s=150.0)
    assert finished and batch.finished.all()
    assert abs(batch.survey_time_s[0] - done_t) < 0.03 * done_t
    assert abs(batch.cross_track_rmse_m[0] - rmse) < 0.1 * rmse + 0.005
    assert abs(batch.depth_rmse_m[0] - depth_rmse) < 0.1 * depth_rmse + 0.005
    # the vehicle beside it, in still water, flies its own survey
    assert batch.cross_track_rmse_m[1] != batch.cross_track_rmse_m[0]


def test_a_stronger_cross_current_pushes_the_survey_off_its_lanes(vehicle):
    mission = lawnmower(lanes=2, lane_length_m=8.0, lane_spacing_m=2.0, depth_m=1.5, speed_m_s=0.45)
    vehicles = [with_current(vehicle, 0.0, c) for c in (0.0, 0.3)]
    r = fly_survey_batch(vehicles, [AutopilotParams()] * 2, mission, duration_s=120.0)
    assert r.max_cross_track_m[1] > r.max_cross_track_m[0] + 0.05
    assert r.finished[0]
