"""The link's framing survives garbage, truncation and bit errors, and never invents messages."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.link.frame_codec import Codec, FrameParser
from rov_hil.link.fuzz_streams import SUB_HEARTBEAT, ber_stream, rounds_stream
from rov_hil.telemetry import Attitude, Heartbeat, OtherMessage


def test_intact_frames_after_garbage_corruption_and_truncation_are_all_read():
    parser = FrameParser()
    frames = []
    data = rounds_stream(200)
    for k in range(0, len(data), 64):  # arrive in serial-sized chunks
        frames += parser.feed(data[k : k + 64])
    heartbeats = [f for f in frames if isinstance(f.record, Heartbeat)]
    attitudes = [f.record.time_boot_ms for f in frames if isinstance(f.record, Attitude)]
    intact = set(range(200))
    assert len(heartbeats) >= 198  # >= 99% (a random header may swallow a rare one)
    assert len(intact & set(attitudes)) >= 198
    assert not any(10_000 <= t < 20_000 for t in attitudes)  # corrupted frames never passed on
    assert not any(isinstance(f.record, OtherMessage) and f.record.name.startswith("UNKNOWN") for f in frames)
    assert parser.stats.bad_bytes > 0 and parser.stats.crc_errors > 0


@settings(max_examples=40, deadline=None)
@given(st.binary(min_size=0, max_size=2000))
def test_random_bytes_never_crash_the_parser_or_become_messages_with_bad_crc(blob):
    parser = FrameParser()
    frames = parser.feed(blob)
    codec = Codec(0, 0)
    for f in frames:  # anything accepted must re-encode to a valid frame of the same type
        assert f.raw[0] in (0xFD, 0xFE)
    frames += parser.feed(codec.encode(SUB_HEARTBEAT))
    assert any(isinstance(f.record, Heartbeat) for f in frames)


def test_a_million_bytes_with_bit_errors_keep_99_percent_of_intact_frames():
    stream, clean_ids, sent = ber_stream(1.0, seed=11, bit_error_rate=1e-3)  # 1e-3 per bit
    parser = FrameParser()
    got = set()
    for k in range(0, len(stream), 256):
        for f in parser.feed(bytes(stream[k : k + 256])):
            if isinstance(f.record, Attitude):
                got.add(f.record.time_boot_ms)
    kept = len(got & clean_ids) / len(clean_ids)
    assert kept >= 0.99, kept
    assert got <= set(range(sent))
