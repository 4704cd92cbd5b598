"""A real log of another vehicle (tests/data/README.md: a BlueROV2 Heavy under ArduSub, recorded
by QGroundControl through BlueOS): read whole, its vehicle found among five senders and
recognised, replayed with its pose, depth and ESC outputs and no relay figures, and refused
by the diagnosis in one line that says why and what it would need."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from pymavlink import mavutil

from rov_hil.cli.main import main
from rov_hil.console import rrd_check
from rov_hil.link.flightlog import read_flight

LOG = Path(__file__).parent / "data" / "ardusub-bluerov2-heavy.tlog"


def pymavlink_counts() -> Counter:
    """What pymavlink's own reader finds in the log, per (system, component, type)."""
    log = mavutil.mavlink_connection(str(LOG), dialect="ardupilotmega")
    counts: Counter = Counter()
    while (msg := log.recv_match()) is not None:
        counts[(msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type())] += 1
    return counts


def test_the_log_reads_whole_as_pymavlink_reads_it_and_its_vehicle_is_the_arduSub_autopilot():
    counts = pymavlink_counts()
    flight = read_flight(LOG)
    reading = flight.reading
    assert reading.clean and not reading.skipped_lines()
    assert reading.messages == sum(counts.values()) == 10027
    assert set(reading.by_source) == {(1, 1), (1, 100), (1, 194), (1, 220), (255, 190)}
    assert flight.vehicle.key == (1, 1) and flight.vehicle.name == "an ArduSub submarine"
    assert flight.pick.reason == "the only autopilot in the log" and flight.pick.others == []
    assert len(flight.attitude) == counts[(1, 1, "ATTITUDE")]
    assert len(flight.depth) == counts[(1, 1, "SCALED_PRESSURE2")]
    out = flight.outputs
    assert not out.relays and out.thrusters == tuple(range(1, 9)) and 1100 <= out.low_us < out.high_us <= 1900
    assert out.drive().startswith("8 thrusters on ESCs (servo1-8 at ")
    assert 1.9 < out.rate_hz < 2.1


def test_replay_shows_its_pose_depth_and_outputs_and_no_relay_figures(tmp_path, capsys):
    rrd = tmp_path / "ardusub.rrd"
    assert main(["replay", str(LOG), "--out", str(rrd)]) == 0
    captured = capsys.readouterr()
    out, err = captured.out, captured.err
    assert err == ""  # nothing damaged, nothing missing
    assert "read 10027 messages from 5 sender(s), 68.5 s from 2023-05-04 17:18:56 UTC" in out
    assert ("senders: 1/1 submarine, ArduPilot, 1/100 camera, 1/194 onboard controller, 1/220 no heartbeat, "
            "255/190 ground station") in out
    assert "the vehicle: 1/1, an ArduSub submarine (the only autopilot in the log); outputs: 8 thrusters" in out
    assert "no relays on this vehicle: no relay wear" in out
    assert "relay operations" not in out and "life" not in out
    attitudes = pymavlink_counts()[(1, 1, "ATTITUDE")]
    assert f"10027 messages, {attitudes} poses -> {rrd}" in out
    ok, msg = rrd_check.verify(rrd)
    assert ok, msg
    poses = [r for r in rrd_check.entity_rows(rrd, "/world/vehicle") if r.times]
    assert len(poses) == attitudes
    depth = [r for r in rrd_check.entity_rows(rrd, "/plots/depth") if r.times]
    assert len(depth) == pymavlink_counts()[(1, 1, "SCALED_PRESSURE2")]
    outputs = [r for r in rrd_check.entity_rows(rrd, "/plots/outputs") if r.times]
    assert len(outputs) == pymavlink_counts()[(1, 1, "SERVO_OUTPUT_RAW")]
    widths = [w for r in outputs for v in r.values.values() if isinstance(v, list) for w in v]
    assert widths and max(widths) > 1700 and min(widths) >= 1100  # pulse widths, not relay levels
    assert not [r for r in rrd_check.entity_rows(rrd, "/plots/relays") if r.times]
    assert not [r for r in rrd_check.entity_rows(rrd, "/world/vehicle/thrusters") if r.times]


def test_diagnose_says_in_one_line_why_this_vehicle_file_cannot_and_what_it_would_need(tmp_path, capsys):
    out = tmp_path / "diagnosis"
    assert main(["diagnose", str(LOG), "--out", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith(f"hil diagnose: {LOG}: cannot diagnose with AMC ROV-IV's vehicle file: ")
    assert "the log is of an ArduSub submarine with 8 thrusters on ESCs (servo1-8 at " in line
    assert "not relays" in line and "relay-switched thrusters only" in line
    assert "a vehicle file for it (its 8 thrusters and their ESC thrust curves" in line
    assert "here SERVO_OUTPUT_RAW comes at 2.0 Hz" in line
    assert not out.exists()


def test_a_system_that_is_not_in_the_log_is_one_line(capsys):
    assert main(["diagnose", str(LOG), "--system", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"hil diagnose: {LOG}: no system 2 in this log (its systems: 1, 255)"


def test_its_outputs_are_not_flown_as_relays_by_the_model(tmp_path, capsys):
    assert main(["sim", "--inputs", str(LOG), "--out", str(tmp_path / "x.tlog")]) == 2
    err = capsys.readouterr().err.strip()
    assert "8 thrusters on ESCs" in err and "cannot be flown as AMC ROV-IV's relays" in err
    assert not (tmp_path / "x.tlog").exists()


def test_the_console_refuses_it_rather_than_show_relays_it_does_not_have(capsys, monkeypatch):
    import sys

    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    assert main(["replay", str(LOG), "--console"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--console shows a relay vehicle's thrusters" in err and "ArduSub submarine" in err
