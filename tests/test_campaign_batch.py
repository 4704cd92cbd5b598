"""The batch flights a sweep task runs are the single-vehicle model, relays and autopilot, N at once."""

from __future__ import annotations

import dataclasses

import pytest

from rov_hil.campaign.batch_flight import fly_programme_batch, fly_survey_batch
from rov_hil.control.autopilot import AutopilotParams
from rov_hil.control.mission import lawnmower
from rov_hil.model import Simulator, initial_state
from rov_hil.model.programmes import programme
from rov_hil.sim.manoeuvres import fly_manoeuvre, with_current
from rov_hil.sim.tasks import survey_mission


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


def test_the_batch_survey_is_the_survey_hil_sim_flies(vehicle):
    """The sweep's survey is the onboard law hil sim flies (timed steering, the budgeted
    synchronous bank, noisy sensors): vehicle j with seed j reports hil sim's metrics."""
    mission = survey_mission()
    drifting = with_current(vehicle, 0.0, 0.1)
    fleet = [drifting, vehicle]
    params = [AutopilotParams.for_budget(v.relay_budget) for v in fleet]
    batch = fly_survey_batch(fleet, params, mission, duration_s=240.0, seeds=[3, 4])
    for j, (east_m_s, seed) in enumerate(((0.1, 3), (0.0, 4))):
        alone = fly_manoeuvre("survey", vehicle, seed=seed, current_east_m_s=east_m_s)
        assert batch.finished[j]
        assert batch.survey_time_s[j] == alone.metric("survey time")
        assert batch.cross_track_rmse_m[j] == pytest.approx(alone.metric("cross-track RMSE"), rel=1e-12)
        assert batch.depth_rmse_m[j] == pytest.approx(alone.metric("depth RMSE"), rel=1e-12)
        assert batch.relay_switches_per_min[j] == pytest.approx(alone.metric("relay switches"), rel=1e-12)
    # the vehicle beside it, in still water, flies its own survey
    assert batch.cross_track_rmse_m[1] != batch.cross_track_rmse_m[0]


def test_a_stronger_cross_current_pushes_the_survey_off_its_lanes(vehicle):
    mission = lawnmower(lanes=2, lane_length_m=8.0, lane_spacing_m=2.0, depth_m=1.5, speed_m_s=0.45)
    vehicles = [with_current(vehicle, 0.0, c) for c in (0.0, 0.3)]
    r = fly_survey_batch(vehicles, [AutopilotParams()] * 2, mission, duration_s=120.0)
    assert r.max_cross_track_m[1] > r.max_cross_track_m[0] + 0.05
    assert r.finished[0]
