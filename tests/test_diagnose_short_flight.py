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


def test_servo_output_raw_at_one_hertz_is_named_too_slow(flight, tmp_path, capsys):
    slow = tmp_path / "slow.tlog"
    last = [-1.0]

    def keep(e, t):
        if not isinstance(e.frame.record, ServoOutputRaw):
            return True
        if t - last[0] >= 1.0:
            last[0] = t
            return True
        return False

    rewritten(flight, slow, keep)
    line = diagnose_error(slow, tmp_path, capsys)
    assert "too little usable flight for a diagnosis" in line
    assert line.endswith("SERVO_OUTPUT_RAW comes at 1.0 Hz, too slow: a segment needs one at least every 0.5 s")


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
