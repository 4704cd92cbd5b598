"""When a flight has too little usable time for a diagnosis, the one-line error names the
stream that cut it short: missing, too slow, or pausing."""

from __future__ import annotations

import re

import pytest

from rov_hil.cli.main import main
from rov_hil.link.tlog import TlogWriter, read_tlog
from rov_hil.telemetry import Attitude, ServoOutputRaw


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tlog = tmp_path_factory.mktemp("short") / "flight.tlog"
    assert main(["sim", "--programme", "mixed", "--duration", "12", "--out", str(tlog)]) == 0
    return tlog


def rewritten(source, path, keep) -> None:
    """A copy of a log with only the records keep(entry, t_s) accepts (t_s: since its first)."""
    entries = list(read_tlog(source))
    t0 = entries[0].t_wall_usec
    with TlogWriter(path) as log:
        for e in entries:
            if keep(e, (e.t_wall_usec - t0) / 1e6):
                log.write(e.frame.raw, e.t_wall_usec)


def diagnose_error(path, tmp_path, capsys) -> str:
    capsys.readouterr()
    assert main(["diagnose", str(path), "--out", str(tmp_path / "d"), "--no-rrd"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1, err
    return err[0]


def one_hertz_servo(source, path) -> None:
    last = [-1.0]

    def keep(e, t):
        if not isinstance(e.frame.record, ServoOutputRaw):
            return True
        if t - last[0] >= 1.0:
            last[0] = t
            return True
        return False

    rewritten(source, path, keep)


def test_servo_output_raw_at_one_hertz_is_used_where_the_rates_place_its_changes(flight, tmp_path, capsys):
    """A coarse actuator stream is not refused for its rate alone: the 12 s flight's one relay
    change is placed from the measured velocities, and the diagnosis says how it was."""
    slow = tmp_path / "slow.tlog"
    one_hertz_servo(flight, slow)
    capsys.readouterr()
    assert main(["diagnose", str(slow), "--out", str(tmp_path / "d"), "--no-rrd"]) == 0
    err = capsys.readouterr().err
    assert "SERVO_OUTPUT_RAW at 1 Hz with no record at the relays' changes: 1 of 1 changes placed" in err, err


def test_servo_output_raw_at_one_hertz_is_refused_with_the_rate_needed_where_a_change_cannot_be_placed(tmp_path,
                                                                                                      capsys):
    longer = tmp_path / "flight30.tlog"
    assert main(["sim", "--programme", "mixed", "--duration", "30", "--out", str(longer)]) == 0
    slow = tmp_path / "slow.tlog"
    one_hertz_servo(longer, slow)
    line = diagnose_error(slow, tmp_path, capsys)
    assert re.search(r"SERVO_OUTPUT_RAW comes at 1 Hz with no record at the relays' changes, and \d+ of \d+ "
                     r"changes cannot be placed .* \(SERVO_OUTPUT_RAW at every change, or at \d+ Hz\)$", line), line


def test_pauses_of_attitude_are_named_with_their_count(flight, tmp_path, capsys):
    gappy = tmp_path / "gappy.tlog"
    rewritten(flight, gappy, lambda e, t: not (isinstance(e.frame.record, Attitude) and t % 2.0 > 1.6 and t < 11))
    line = diagnose_error(gappy, tmp_path, capsys)
    assert "too little usable flight for a diagnosis" in line
    assert "ATTITUDE pauses longer than 0.25 s 5 time(s)" in line, line


def test_a_missing_stream_is_named(flight, tmp_path, capsys):
    none = tmp_path / "none.tlog"
    rewritten(flight, none, lambda e, t: not isinstance(e.frame.record, ServoOutputRaw))
    assert "no SERVO_OUTPUT_RAW" in diagnose_error(none, tmp_path, capsys)


def test_a_flight_too_short_in_itself_says_so(flight, tmp_path, capsys):
    short = tmp_path / "short.tlog"
    rewritten(flight, short, lambda e, t: t < 6.0)
    line = diagnose_error(short, tmp_path, capsys)
    assert "too little usable flight for a diagnosis" in line
    assert re.search(r"the flight is 5\.\d s long where ATTITUDE, SERVO_OUTPUT_RAW, SCALED_PRESSURE2 all report$", line)
