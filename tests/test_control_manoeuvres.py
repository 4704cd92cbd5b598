"""Closed-loop control under relay actuation, in a 0.1 m/s current with sensor noise on."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from rov_hil.control.autopilot import Autopilot, NavState, PilotInput, mix
from rov_hil.control.mission import MissionFileError, dump_mission, lawnmower, load_mission
from rov_hil.control.pid import Pid, PidGains
from rov_hil.model import load_vehicle
from rov_hil.sim.manoeuvres import MANOEUVRES, fly_manoeuvre

CROSS_CURRENT = 0.1  # m/s east, across the survey's north-south lanes


@pytest.fixture(scope="module")
def results():
    v = load_vehicle()
    return {name: fly_manoeuvre(name, v, seed=5, current_east_m_s=CROSS_CURRENT)
            for name in ("depth_hold", "heading_hold", "survey")}


def test_depth_hold_settles_within_5_cm_and_spares_the_relays(results):
    r = results["depth_hold"]
    assert r.metric("depth RMSE") <= 0.05 and r.metric("steady depth error") <= 0.05
    assert r.metric("relay switches") <= 60  # operations of all six physical relays
    assert r.metric("settling time") < 30


def test_heading_hold_keeps_heading_within_3_degrees_within_180_relay_operations_a_minute(results):
    r = results["heading_hold"]
    assert r.metric("heading RMSE") <= 3.0
    assert r.metric("relay switches") <= 180
    # The pair switches together and corrects one thruster at a time: no reversing.
    assert r.metric("relay P_REV") + r.metric("relay S_REV") <= 10


def test_lawnmower_survey_tracks_lanes_within_15_cm_rms_at_300_relay_operations_a_minute(results):
    r = results["survey"]
    assert r.metric("cross-track RMSE") <= 0.15
    assert r.metric("relay switches") <= 300
    assert math.isfinite(r.metric("survey time")), r.notes


def test_every_closed_loop_manoeuvre_reports_each_relay_and_the_projected_life(results):
    for r in results.values():
        w = r.wear
        assert w is not None and w.seconds > 0
        per_relay = sum(r.metric(f"relay {name}") for name in w.ops)
        assert per_relay == pytest.approx(r.metric("relay switches"))
        # an operation count is never below the level changes it was made of
        assert r.metric("relay switches") >= r.metric("thruster level changes")
        life = next(m for m in r.metrics if m.name == "shortest relay life")
        assert life.value == pytest.approx(w.min_life_h) and w.worst_relay in life.line()
        assert life.line().startswith("shortest relay life: ") and life.line().endswith(", at this rate)")


def test_survey_without_current_compensation_would_miss_the_bar():
    # The same survey with the drift estimate disabled (no ground velocity) and no ILOS
    # integral: proves the bar above measures the guidance, not an easy case.
    from rov_hil.control.autopilot import AutopilotParams

    weak = AutopilotParams(los_integral_gain=0.0, drift_filter_s=1e9)
    r = fly_manoeuvre("survey", load_vehicle(), seed=5, current_east_m_s=0.2, autopilot_params=weak)
    assert r.metric("cross-track RMSE") > 0.15


def test_pid_boundary_layer_and_deadzone_ask_nothing_for_small_errors():
    pid = Pid(PidGains(kp=2.0, kd=1.0, boundary=0.05, output_deadzone=0.05))
    assert pid.update(0.0, 0.04, 0.0) == 0.0
    assert pid.update(0.1, 0.5, 0.0) == pytest.approx(0.9)
    assert pid.update(0.2, 5.0, 0.0) == 1.0


def test_mixing_keeps_yaw_authority_at_full_surge():
    port, stbd = mix(1.0, 0.4)
    assert port - stbd == pytest.approx(0.8)
    assert max(abs(port), abs(stbd)) <= 1.0


def test_surface_mode_drives_up_until_surfaced():
    ap = Autopilot()
    deep = NavState(0.0, 2.0, 0.0, 0.0, 0.0)
    assert ap.update("SURFACE", deep, PilotInput())[2] == -1.0  # negative vertical = up
    assert ap.update("SURFACE", NavState(1.0, 0.05, 0.0, 0.0, 0.0), PilotInput())[2] == 0.0


def test_out_of_range_gain_is_refused():
    with pytest.raises(ValueError, match="DEPTH_KP must be in"):
        Autopilot().set_parameter("DEPTH_KP", float("nan"))


def test_mission_file_round_trip_and_errors(tmp_path):
    m = lawnmower(lanes=2)
    path = tmp_path / "m.toml"
    path.write_text(dump_mission(m))
    assert load_mission(path).waypoints == m.waypoints
    path.write_text(dump_mission(m).replace("depth_m = 1.0", "depth_m = -1.0", 1))
    with pytest.raises(MissionFileError, match="depth_m in waypoint 1 must not be negative"):
        load_mission(path)


def test_every_manoeuvre_prints_named_metrics(tmp_path):
    for name in MANOEUVRES:
        if name in ("depth_hold", "heading_hold", "survey"):
            continue
        r = fly_manoeuvre(name, load_vehicle())
        assert r.metrics and all(":" in m.line() for m in r.metrics)


def test_sim_manoeuvre_command_prints_metrics_and_plots(tmp_path):
    png, tlog = tmp_path / "survey.png", tmp_path / "survey.tlog"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "rov_hil.cli.main",
            "sim",
            "--manoeuvre",
            "survey",
            "--current",
            "0",
            "0.1",
            "--plot",
            str(png),
            "--out",
            str(tlog),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "cross-track RMSE: " in proc.stdout
    assert png.stat().st_size > 10_000 and tlog.stat().st_size > 100_000


def _level_changes(values) -> int:
    return sum(a != b for a, b in zip(values, values[1:]))


def test_a_heading_correction_finer_than_a_pulse_rides_on_a_surge_edge_at_no_operation():
    from rov_hil.control.steering import SteeringParams, TimedSteering

    def fly(error_rad: float):
        steer = TimedSteering(SteeringParams(surge_cycle_s=4.0))
        rows = [(k * 0.02, *steer.update(k * 0.02, 0.5, error_rad, 0.0), steer.surge_level) for k in range(500)]
        return steer, rows

    # 2 deg to starboard at rest: a minimum pulse would turn the vehicle ~13 deg, so none is made.
    steer, rows = fly(math.radians(2.0))
    assert steer.corrections == 0 and steer.edge_corrections >= 2
    port, stbd, surge = ([r[i] for r in rows] for i in (1, 2, 3))
    lag = [k for k, r in enumerate(rows) if r[1] != r[2]]
    assert lag and all(rows[k][1] > rows[k][2] for k in lag)  # port leads: a turn to starboard
    # Only at surge edges, so one 20 ms tick each: finer than any pulse could be.
    assert all(rows[k][3] != rows[k - 1][3] for k in lag) and steer.params.min_pulse_s > 0.02
    # Each thruster switches exactly when the surge does: the correction adds no operation.
    assert _level_changes(port) == _level_changes(stbd) == _level_changes(surge) > 0
    # ... and while it is wanted, the surge's edge comes early (within its hysteresis).
    _, calm = fly(0.0)
    first_edge = lambda rs: next(r[0] for r in rs if r[3] != 0)
    assert first_edge(rows) < first_edge(calm)
    assert _level_changes([r[3] for r in calm]) > 0


def test_a_lagging_vehicle_that_slows_into_each_lane_end_overshoots_the_next_lane_less():
    """A thruster lag of 0.35 s turns the vehicle late: at full thrust it overshoots each new
    lane; slowing over AUTO_SLOW_M before each lane's end (AUTO_FULL_THR off) keeps it closer."""
    import dataclasses

    from rov_hil.control.autopilot import AutopilotParams

    vehicle = load_vehicle()
    lag = vehicle.effects.with_effect("thruster_lag", {"time_constant_s": 0.35})
    lagged = dataclasses.replace(vehicle, effects=lag)

    def worst(**params):
        ap = AutopilotParams.for_budget(lagged.relay_budget, **params)
        r = fly_manoeuvre("survey", lagged, seed=1, current_east_m_s=0.1, autopilot_params=ap, stop_when_done=True)
        return r.metric("maximum cross-track error"), r.metric("cross-track RMSE")

    full_max, full_rms = worst()
    slow_max, slow_rms = worst(auto_full_thrust=0.0, auto_slow_m=2.6)
    assert slow_max < 0.8 * full_max and slow_rms < full_rms
