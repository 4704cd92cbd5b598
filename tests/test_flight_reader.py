"""Reading flights: the vehicle clock, its wraps and resets, and missing channels."""

from __future__ import annotations

from rov_hil.link.flightlog import read_flight
from rov_hil.link.frame_codec import Codec
from rov_hil.link.tlog import TlogWriter
from rov_hil.telemetry import Attitude, ScaledPressure2, ServoOutputRaw


def _write(path, records):
    codec = Codec(1, 1)
    with TlogWriter(path) as tlog:
        for i, rec in enumerate(records):
            tlog.write(codec.encode(rec), 1_700_000_000_000_000 + i * 20_000)


def _att(ms):
    return Attitude(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_servo_clock_is_unwrapped_past_its_32_bit_rollover(tmp_path):
    # 4294.9 s into a flight the uint32 microsecond counter of SERVO_OUTPUT_RAW wraps to 0.
    base_ms = 4_294_900
    records = []
    for k in range(10):
        ms = base_ms + 20 * k
        records += [_att(ms), ServoOutputRaw((ms * 1000) % 2**32, (1900, 1900, 1500, 0, 0, 0, 0, 0))]
    path = tmp_path / "long.tlog"
    _write(path, records)
    f = read_flight(path)
    assert f.clock_resets_s == []
    assert abs(f.servo.t_s[-1] - f.attitude.t_s[-1]) < 1e-6


def test_a_reboot_is_reported_and_the_clock_stays_monotonic(tmp_path):
    records = [_att(ms) for ms in range(10_000, 20_000, 20)] + [_att(ms) for ms in range(500, 5_000, 20)]
    path = tmp_path / "reboot.tlog"
    _write(path, records)
    f = read_flight(path)
    assert len(f.clock_resets_s) == 1
    assert (f.attitude.t_s[1:] > f.attitude.t_s[:-1]).all()
    assert any("clock reset" in note for note in f.problems())


def test_a_flight_without_positioning_says_so(tmp_path):
    path = tmp_path / "nopos.tlog"
    _write(path, [_att(ms) for ms in range(0, 1000, 20)] + [ScaledPressure2(1000, 1023.0)])
    f = read_flight(path)
    assert f.position is None
    assert any("LOCAL_POSITION_NED" in note for note in f.problems())
