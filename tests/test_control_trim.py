"""The timed steering's trim: a weak main thruster's steady yaw moment met by holding the
stronger one off for a share of the surge, fixed from the model or learnt in flight."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.control.autopilot import AutopilotParams
from rov_hil.control.steering import SteeringParams, TimedSteering
from rov_hil.model import load_vehicle
from rov_hil.sim.manoeuvres import fly_manoeuvre
from rov_hil.tune.space import MODEL_TRIM_KP, model_guesses, model_trim


def weak(thruster: str, gain: float):
    vehicle = load_vehicle()
    return dataclasses.replace(vehicle, effects=vehicle.effects.with_effect("thruster_gain", {thruster: gain}))


def hold(vehicle, seed: int = 1, **params):
    """(heading errors after 20 s [deg], relay operations a minute) of the heading hold."""
    r = fly_manoeuvre("heading_hold", vehicle, seed=seed, current_east_m_s=0.1,
                      autopilot_params=AutopilotParams.for_budget(vehicle.relay_budget, **params), stop_when_done=True)
    t = r.track
    err = np.degrees(np.angle(np.exp(1j * (t[:, 4] - math.radians(90.0)))))[t[:, 0] > 20.0]
    return err, r.metric("relay switches")


def test_the_model_trim_holds_the_stronger_thruster_off_by_the_weaker_ones_shortfall():
    assert model_trim(load_vehicle()) == pytest.approx(0.0, abs=1e-9)
    assert model_trim(weak("port", 0.7)) == pytest.approx(0.3, abs=1e-6)
    assert model_trim(weak("starboard", 0.8)) == pytest.approx(-0.2, abs=1e-6)
    # the model's guess is offered only where a trim is wanted, and only for the heading hold
    assert model_guesses("heading_hold", load_vehicle(), {"STEER_TRIM": 0.0}) == []
    # the model's trim alone, and steering by the heading error too
    assert model_guesses("heading_hold", weak("port", 0.7), {"STEER_TRIM": 0.0}) == [
        {"STEER_TRIM": pytest.approx(0.3)}, {"STEER_TRIM": pytest.approx(0.3), "STEER_TRIM_KP": MODEL_TRIM_KP}]
    assert model_guesses("depth_hold", weak("port", 0.7), {"STEER_TRIM": 0.0}) == []
    # a switch is tried the other way from its start too: CMA-ES's small steps may not cross it
    assert model_guesses("survey", load_vehicle(), {"AUTO_FULL_THR": 1.0}) == [{"AUTO_FULL_THR": 0.0}]


def test_a_weak_port_thruster_pulls_the_hold_off_course_and_a_trim_brings_it_back():
    vehicle = weak("port", 0.7)
    untrimmed, ops_untrimmed = hold(vehicle)
    # untrimmed the weak side wins between corrections: the heading sits to port of the target
    assert np.mean(untrimmed) < -6.0
    # the model's trim, learnt on from there (the corrections at rest are lopsided too: a
    # turn to starboard is a pulse of the weak thruster)
    trimmed, ops_trimmed = hold(vehicle, steer_trim=model_trim(vehicle), steer_trim_ki=0.3)
    assert abs(np.mean(trimmed)) < 0.3 * abs(np.mean(untrimmed))
    assert ops_trimmed < 0.8 * ops_untrimmed


def test_with_a_trim_the_weak_thruster_holds_the_heading_bar_that_no_timing_alone_reaches():
    # the timing `hil tune` chose for a port thruster at 0.70 (bench/RESULTS.md): with its trim
    # the hold meets 3 deg at 180 operations a minute; the same timing without it does not
    # (the best untrimmed tune held 13.6 deg within 180 a minute)
    vehicle = weak("port", 0.7)
    timing = dict(steer_band_rad=0.0723, steer_lead_s=0.094, steer_gap_s=0.391, steer_surge_cycle_s=24.8,
                  steer_turn_rad=0.324)
    trimmed, ops_trimmed = hold(vehicle, steer_trim=0.413, steer_trim_ki=0.588, **timing)
    untrimmed, _ = hold(vehicle, **timing)
    assert np.sqrt(np.mean(trimmed**2)) <= 3.0 and ops_trimmed <= 180
    assert np.sqrt(np.mean(untrimmed**2)) > 6.0


def test_a_learnt_trim_takes_the_offset_away_without_being_told_the_weak_side():
    vehicle = weak("port", 0.7)
    untrimmed, _ = hold(vehicle)
    learnt, _ = hold(vehicle, steer_trim=0.0, steer_trim_ki=1.0)
    assert abs(np.mean(learnt)) < 0.3 * abs(np.mean(untrimmed))


def test_a_matched_pair_flies_as_before_with_no_trim():
    # no trim, no learning, no steering by it: the same flight, tick for tick, as the law without the term
    err0, ops0 = hold(load_vehicle())
    err1, ops1 = hold(load_vehicle(), steer_trim=0.0, steer_trim_ki=0.0, steer_trim_kp=0.0)
    assert np.array_equal(err0, err1) and ops0 == ops1


def test_a_trim_that_steers_by_the_heading_error_holds_as_close_with_fewer_operations():
    # The weak-thruster hold of `hil tune`'s timing: the trim's own cycling steers it finely
    # (STEER_TRIM_KP), so fewer corrections are wanted. Over ten seeds at this timing:
    # 2.18 -> 1.87 deg mean, 183 -> 148 operations a minute.
    vehicle = weak("port", 0.7)
    timing = dict(steer_band_rad=0.0804, steer_lead_s=0.146, steer_gap_s=0.268, steer_surge_cycle_s=8.0,
                  steer_turn_rad=0.176, steer_trim=0.254, steer_trim_ki=0.256)
    alone = [hold(vehicle, seed=s, **timing) for s in (1, 2, 3)]
    steering = [hold(vehicle, seed=s, steer_trim_kp=2.0, **timing) for s in (1, 2, 3)]
    rmse = lambda rows: np.mean([np.sqrt(np.mean(e**2)) for e, _ in rows])
    ops = lambda rows: np.mean([o for _, o in rows])
    assert ops(steering) < 0.9 * ops(alone)
    assert rmse(steering) <= 1.05 * rmse(alone)


@settings(max_examples=30, deadline=None)
@given(error_rad=st.floats(0.02, 0.4), astern=st.booleans())
def test_the_trim_steers_by_its_share_per_radian_towards_the_target_ahead_and_astern(error_rad, astern):
    """With no trim of its own, a trim_kp trim holds off for kp x error of the surge the
    thruster whose absence turns the vehicle to the target: starboard ahead, port astern
    (holding starboard off turns right ahead and left astern)."""
    kp = 1.5
    steer = TimedSteering(SteeringParams(trim_kp=kp, band_rad=10.0, min_gap_s=0.5))  # no corrections
    demand = -1.0 if astern else 1.0
    levels = np.array([steer.update(0.02 * k, demand, error_rad, 0.0) for k in range(3000)])
    held, runs = (levels[:, 0], levels[:, 1]) if astern else (levels[:, 1], levels[:, 0])
    assert np.all(runs == demand)
    assert np.mean(held == 0.0) == pytest.approx(min(0.9, kp * error_rad), abs=0.01)


@settings(max_examples=30, deadline=None)
@given(error_rad=st.floats(0.01, 0.3), astern=st.booleans(), trim=st.floats(-0.4, 0.4))
def test_the_learning_turns_the_vehicle_towards_the_target_ahead_and_astern(error_rad, astern, trim):
    """Holding starboard off turns right ahead and left astern: a heading error to starboard
    (positive) grows the starboard trim ahead and shrinks it astern."""
    steer = TimedSteering(SteeringParams(trim=trim, trim_ki=1.0, band_rad=10.0))  # no corrections
    demand = -1.0 if astern else 1.0
    for k in range(50):
        steer.update(0.02 * k, demand, error_rad, 0.0)
    learnt = float(steer._state["trim_learned"][0])
    assert (learnt < 0) if astern else (learnt > 0)
    assert learnt == pytest.approx((-1 if astern else 1) * error_rad * 0.02 * 49, rel=1e-6)


def test_the_trim_holds_the_stronger_thruster_off_for_its_share_of_the_surge():
    steer = TimedSteering(SteeringParams(trim=0.3, band_rad=10.0, min_gap_s=0.5))
    levels = np.array([steer.update(0.02 * k, 1.0, 0.0, 0.0) for k in range(3000)])
    assert np.all(levels[:, 0] == 1.0)  # the weak port thruster runs throughout
    assert np.mean(levels[:, 1] == 0.0) == pytest.approx(0.3, abs=0.01)
    # the starboard relay's switching: a trim cycle is about two gaps at duty one half
    switches = np.count_nonzero(np.diff(levels[:, 1]))
    cycle_s = 2 * 60.0 / switches
    assert cycle_s == pytest.approx(2 * (0.5 / 4) / (0.3 * 0.7), rel=0.1)
