""".tlogs as they come from the world: garbage between records, a cut last record, frames of a
dialect we do not know, frames whose checksum fails, MAVLink 1 frames, several systems in one
log. Only real damage is called damage, every message around it is read, and the reading says
what it read."""

from __future__ import annotations

import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v10 import ardupilotmega as mavlink1

from rov_hil.cli.main import main
from rov_hil.errors import UserError
from rov_hil.link.flightlog import read_flight
from rov_hil.link.frame_codec import Codec, message_name_of
from rov_hil.link.tlog import TlogReading, TlogWriter, read_tlog
from rov_hil.telemetry import MAV_AUTOPILOT_GENERIC, MAV_STATE_ACTIVE, MAV_TYPE_SUBMARINE, Attitude, Heartbeat


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    tlog = tmp_path_factory.mktemp("messy") / "clean.tlog"
    assert main(["sim", "--programme", "mixed", "--duration", "2", "--out", str(tlog)]) == 0
    return tlog


def records(tlog) -> list[bytes]:
    """The log's records (stamp + frame), split at their boundaries."""
    data = tlog.read_bytes()
    out, pos = [], 0
    for entry in read_tlog(tlog):
        size = 8 + len(entry.frame.raw)
        out.append(data[pos : pos + size])
        pos += size
    assert pos == len(data)
    return out


def read(data: bytes, tmp_path, name="x.tlog") -> tuple[list, TlogReading]:
    path = tmp_path / name
    path.write_bytes(data)
    reading = TlogReading()
    return list(read_tlog(path, reading)), reading


def stamp_of(record: bytes) -> int:
    return struct.unpack(">Q", record[:8])[0]


def test_a_clean_log_reads_whole_and_says_what_it_read(clean):
    reading = TlogReading()
    entries = list(read_tlog(clean, reading))
    assert reading.clean and reading.summary() == "log intact" and not reading.skipped_lines()
    assert reading.messages == len(entries) == len(records(clean))
    assert dict(reading.by_source) == {(1, 1): len(entries)}
    assert reading.read_line().startswith(f"{len(entries)} messages from 1 sender(s), 2.0 s from ")
    said = read_flight(clean).describe()
    assert said[1:] == ["senders: 1/1 submarine, ArduPilot",
                        "the vehicle: 1/1, a submarine on relays (the only autopilot in the log); outputs: relays on "
                        "servo1-3 (1100, 1500, 1900 us only); SERVO_OUTPUT_RAW at 50.0 Hz"]


GARBAGE = st.binary(min_size=1, max_size=60).filter(lambda b: 0xFD not in b and 0xFE not in b)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cuts=st.lists(st.tuples(st.integers(min_value=1, max_value=300), GARBAGE), min_size=1, max_size=4,
                     unique_by=lambda c: c[0]))
def test_garbage_between_records_is_damage_and_every_message_around_it_is_read(clean, tmp_path, cuts):
    recs = records(clean)
    inserted = dict(cuts)
    data = b"".join(inserted.get(i, b"") + r for i, r in enumerate(recs))
    entries, reading = read(data, tmp_path)
    assert len(entries) == len(recs)
    assert [e.frame.raw for e in entries] == [r[8:] for r in recs]
    assert reading.damaged_places == len(cuts) and reading.damaged_bytes == sum(map(len, inserted.values()))
    assert reading.truncated_at is None
    first = min(inserted)
    assert reading.first_bad_offset == sum(len(r) for r in recs[:first])
    assert "damaged byte(s) in" in reading.summary()


def test_a_cut_last_record_is_a_truncation_and_everything_before_it_is_read(clean, tmp_path):
    recs = records(clean)
    data = b"".join(recs)
    entries, reading = read(data[:-5], tmp_path)
    assert len(entries) == len(recs) - 1
    assert reading.truncated_at == len(data) - len(recs[-1]) and reading.damaged_places == 0
    assert reading.summary() == f"truncated at byte {reading.truncated_at}"


def unknown_frame(seq: int, msgid: int) -> bytes:
    """A MAVLink 2 frame of a message id no dialect of ours knows (its CRC cannot be checked)."""
    payload = bytes([1, 2, 3, 4])
    header = bytes([0xFD, len(payload), 0, 0, seq, 1, 1]) + msgid.to_bytes(3, "little")
    return header + payload + b"\x12\x34"


def test_frames_of_a_dialect_we_do_not_know_are_skipped_whole_and_are_not_damage(clean, tmp_path):
    msgid = 42999
    assert message_name_of(msgid) is None
    recs = records(clean)
    foreign = [recs[i][:8] + unknown_frame(i % 256, msgid) for i in (10, 20, 30)]
    data = b"".join(recs[:10] + [foreign[0]] + recs[10:20] + [foreign[1]] + recs[20:30] + [foreign[2]] + recs[30:])
    entries, reading = read(data, tmp_path)
    assert len(entries) == len(recs)
    assert reading.clean
    assert dict(reading.unknown) == {(msgid, 1, 1): 3}
    assert reading.skipped_lines() == [
        "3 frame(s) of messages the ardupilotmega dialect does not know, skipped whole: id 42999 x3 from 1/1"]


def test_a_frame_whose_checksum_fails_is_skipped_whole_and_is_not_damage(clean, tmp_path):
    recs = records(clean)
    i = next(k for k, r in enumerate(recs) if r[8 + 7] == 30)  # an ATTITUDE (id 30)
    bad = bytearray(recs[i])
    bad[8 + 12] ^= 0x40  # one bit of its payload, as a frame built from other definitions would differ
    data = b"".join(recs[:i] + [bytes(bad)] + recs[i + 1 :])
    entries, reading = read(data, tmp_path)
    assert len(entries) == len(recs) - 1 and reading.clean
    assert dict(reading.bad_crc) == {(30, 1, 1): 1}
    assert "ATTITUDE x1 from 1/1" in reading.skipped_lines()[0]


def test_mavlink_1_frames_are_read_like_mavlink_2(tmp_path):
    mav = mavlink1.MAVLink(None, srcSystem=1, srcComponent=1)
    t0 = 1_700_000_000_000_000
    frames = [mav.heartbeat_encode(MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, 0, 19, MAV_STATE_ACTIVE, 3).pack(mav)]
    frames += [mav.attitude_encode(1000 + 20 * k, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0).pack(mav) for k in range(50)]
    assert all(f[0] == 0xFE for f in frames)
    data = b"".join(struct.pack(">Q", t0 + 20_000 * k) + f for k, f in enumerate(frames))
    entries, reading = read(data, tmp_path, "v1.tlog")
    assert len(entries) == 51 and reading.clean and reading.mavlink1 == 51
    assert "51 of them MAVLink 1" in reading.read_line()
    flight = read_flight(tmp_path / "v1.tlog")
    assert len(flight.attitude) == 50 and flight.attitude.values[0, 0] == pytest.approx(0.1)
    assert flight.vehicle.key == (1, 1)


def second_vehicle(path, system: int, t0_usec: int, attitudes: int) -> None:
    """A log of another submarine (system `system`) with `attitudes` ATTITUDE at 10 Hz."""
    codec = Codec(system, 1)
    with TlogWriter(path) as log:
        for k in range(attitudes):
            if k % 10 == 0:
                log.write(codec.encode(Heartbeat(MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, 0, 19, MAV_STATE_ACTIVE)),
                          t0_usec + 100_000 * k)
            log.write(codec.encode(Attitude(500 + 100 * k, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)), t0_usec + 100_000 * k)


def test_with_several_vehicles_in_a_log_the_one_with_most_attitude_is_picked_and_another_can_be_chosen(
        clean, tmp_path, capsys):
    other = tmp_path / "other.tlog"
    second_vehicle(other, 2, stamp_of(records(clean)[0]), 15)
    both = tmp_path / "both.tlog"
    both.write_bytes(clean.read_bytes() + other.read_bytes())
    ours = read_flight(clean)
    flight = read_flight(both)
    assert flight.vehicle.key == (1, 1) and len(flight.attitude) == len(ours.attitude)
    assert flight.pick.others == [2]
    assert "other vehicles: system 2 (choose with --system N)" in flight.describe()[-1]
    two = read_flight(both, system=2)
    assert two.vehicle.key == (2, 1) and len(two.attitude) == 15
    assert two.attitude.values[0, 2] == pytest.approx(1.0)
    with pytest.raises(UserError, match=r"no system 7 in this log \(its systems: 1, 2\)"):
        read_flight(both, system=7)
    capsys.readouterr()
    assert main(["replay", str(both), "--system", "2", "--out", str(tmp_path / "two.rrd")]) == 0
    out = capsys.readouterr().out
    assert "the vehicle: 2/1, a submarine (system 2, as asked)" in out and ", 15 poses -> " in out
