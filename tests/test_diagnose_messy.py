"""`hil diagnose` on logs as the ground really receives them: gaps, a reboot, lost records,
other systems on the link, a coarse actuator stream (rov_hil.sim.messy makes them from a
tidy simulated flight)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rov_hil.diagnose.data import prepare
from rov_hil.diagnose.harness import fly_hidden
from rov_hil.diagnose.segments import SegmentPlan
from rov_hil.diagnose.terms import residual_forces
from rov_hil.link.flightlog import read_flight
from rov_hil.model import load_vehicle
from rov_hil.sim.messy import Mess, mess_up


@pytest.fixture(scope="module")
def tidy(tmp_path_factory):
    path = tmp_path_factory.mktemp("messy") / "tidy.tlog"
    fly_hidden("none", 11, path, duration_s=40.0)
    return path


@pytest.fixture(scope="module")
def tidy_data(tidy):
    return prepare(read_flight(tidy), load_vehicle())


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(starts=st.lists(st.floats(0.5, 33.0, allow_nan=False), min_size=3, max_size=6, unique=True))
def test_the_residual_force_windows_lie_inside_their_segments_wherever_the_segments_start(tidy_data, starts):
    # A gap or a reboot moves the segments off the replay grid: the windows must still fit.
    vehicle, data = load_vehicle(), tidy_data
    t0 = np.array(sorted(starts))
    plan = SegmentPlan(t0, 3.0, 0.0, 0.02, np.arange(len(t0)) % 3 == 2)
    rf = residual_forces(data, vehicle, plan)
    lo, hi = t0[rf.segment], t0[rf.segment] + plan.length_s
    assert np.all(rf.t_s - 0.25 >= lo - 1e-6) and np.all(rf.t_s + 0.25 <= hi + 1e-6)


@pytest.mark.parametrize("mess", [Mess(gaps=((20.3, 2.0),)), Mess(reboot_at_s=17.7)], ids=["gap", "reboot"])
def test_a_flight_with_a_gap_or_a_reboot_gives_its_residual_forces(tidy, tmp_path, mess):
    path = tmp_path / "messy.tlog"
    mess_up(tidy, mess, path)
    vehicle = load_vehicle()
    from rov_hil.diagnose.segments import plan_segments

    data = prepare(read_flight(path), vehicle)
    rf = residual_forces(data, vehicle, plan_segments(data))
    assert len(rf.t_s) > 100 and all(np.all(np.isfinite(f)) for f in rf.force.values())


def test_records_lost_at_random_are_counted_per_stream(tidy, tmp_path):
    from rov_hil.diagnose.logcheck import log_quality

    path = tmp_path / "lossy.tlog"
    report = mess_up(tidy, Mess(lose_fraction=0.1, seed=3), path)
    quality = log_quality(read_flight(path))
    att = quality.streams["ATTITUDE"]
    assert att.lost == pytest.approx(report.lost["Attitude"], abs=3)  # what was dropped, from the ticks missed
    assert 0.07 < att.fraction < 0.13
    assert any("records lost at random: ATTITUDE" in n for n in quality.notes())


def test_a_crowded_link_keeps_the_vehicles_records_and_names_the_others(tidy, tmp_path):
    path = tmp_path / "crowded.tlog"
    mess_up(tidy, Mess(crowd=True, seed=4), path)
    mine, crowded = read_flight(tidy), read_flight(path)
    assert np.array_equal(mine.attitude.values, crowded.attitude.values)
    assert np.array_equal(mine.servo.values, crowded.servo.values)
    note = next(n for n in prepare(crowded, load_vehicle()).notes if "several senders" in n)
    assert "1/191 (onboard controller" in note and "2/1 (submarine" in note and "255/190 (ground station" in note


def test_a_reboot_restarts_the_clock_and_the_two_flights_are_read_as_one(tidy, tmp_path):
    path = tmp_path / "reboot.tlog"
    mess_up(tidy, Mess(reboot_at_s=20.0, reboot_s=2.0), path)
    flight = read_flight(path)
    assert len(flight.clock_resets_s) == 1 and np.all(np.diff(flight.attitude.t_s) > 0)
    data = prepare(flight, load_vehicle())
    assert len(data.valid_s) == 2 and any("rebooted at 0:2" in n for n in data.notes)


@pytest.mark.parametrize("rate_hz", [2.0, 10.0])
def test_a_coarse_actuator_streams_changes_are_placed_from_the_rates(tidy, tmp_path, rate_hz):
    # The tidy log carries SERVO_OUTPUT_RAW at every change: the true instants.
    from rov_hil.diagnose.servo_timing import _changes

    vehicle = load_vehicle()
    truth = read_flight(tidy).servo
    true_t = truth.t_s[_changes(truth.values)]
    path = tmp_path / "coarse.tlog"
    mess_up(tidy, Mess(servo_rate_hz=rate_hz), path)
    data = prepare(read_flight(path), vehicle)
    true_t = true_t[true_t < data.servo_t_s[-1]]  # a change after the stream's last record is not in it
    assert not data.servo.on_change and data.servo.placed == data.servo.changes == len(true_t)
    placed = data.servo_t_s[_changes(data.servo_levels)]
    assert np.percentile(np.abs(placed - true_t), 90) < 0.012  # a record interval of 100-500 ms
    assert any(f"SERVO_OUTPUT_RAW at {rate_hz:g} Hz" in n for n in data.notes)


def test_a_coarse_stream_whose_changes_cannot_be_placed_is_refused_in_one_line(tmp_path):
    # No positioning and no IMU: a change of the two main relays alike (no turn) or of the
    # vertical one shows in no measured velocity; the random sequence changes off the ticks.
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.errors import UserError
    from rov_hil.link.tlog import TlogWriter, read_tlog
    from rov_hil.telemetry import ScaledImu

    tidy = tmp_path / "blind.tlog"
    fly_hidden("none", 12, tidy, duration_s=120.0, has_position=False)
    bare = tmp_path / "bare.tlog"
    with TlogWriter(bare) as out:
        for e in read_tlog(tidy):
            if not isinstance(e.frame.record, ScaledImu):
                out.write(e.frame.raw, e.t_wall_usec)
    coarse = tmp_path / "coarse.tlog"
    mess_up(bare, Mess(servo_rate_hz=2.0), coarse)
    with pytest.raises(UserError) as err:
        diagnose(coarse, load_vehicle(), workers=1, progress=False)
    msg = str(err.value)
    assert "SERVO_OUTPUT_RAW comes at 2 Hz" in msg and "Hz)" in msg and "\n" not in msg


def test_no_segment_starts_before_the_thrusts_lag_has_settled_after_a_gap(tidy, tmp_path):
    # A relay may have switched unseen inside the gap: the lag state after it is unknown.
    from rov_hil.diagnose.data import ACTUATOR_SETTLE_S
    from rov_hil.diagnose.segments import plan_segments

    path = tmp_path / "gapped.tlog"
    mess_up(tidy, Mess(gaps=((20.3, 2.0),)), path)
    data = prepare(read_flight(path), load_vehicle())
    servo = data.servo_t_s
    gap_end = float(servo[np.argmax(np.diff(servo)) + 1])
    assert 1.9 < gap_end - float(servo[np.argmax(np.diff(servo))]) < 2.2
    starts = plan_segments(data).t0_s
    assert not np.any((starts > gap_end - 3.0) & (starts < gap_end + ACTUATOR_SETTLE_S))
    assert np.any((starts >= gap_end + ACTUATOR_SETTLE_S) & (starts < gap_end + ACTUATOR_SETTLE_S + 3.5))
