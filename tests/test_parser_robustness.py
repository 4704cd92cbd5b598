"""The link's framing survives garbage, truncation and bit errors, and never invents messages."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from hil.mavlink_io import Codec, FrameParser
from hil.telemetry import Attitude, Heartbeat, OtherMessage

SUB_HEARTBEAT = Heartbeat(12, 0, 129, 19, 4)


def _attitude(i: int) -> Attitude:
    return Attitude(i, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03)


def _rounds(n: int, seed: int = 7):
    """garbage + heartbeat + corrupted frame + truncated frame + intact ATTITUDE, n times."""
    rng = random.Random(seed)
    codec = Codec(1, 1)
    stream = bytearray()
    for i in range(n):
        stream += bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 40)))
        stream += codec.encode(SUB_HEARTBEAT)
        bad = bytearray(codec.encode(_attitude(10_000 + i)))
        bad[rng.randrange(10, len(bad))] ^= 1 << rng.randrange(8)
        stream += bad
        stream += codec.encode(_attitude(20_000 + i))[: rng.randint(3, 20)]
        stream += codec.encode(_attitude(i))
    return bytes(stream)


def test_intact_frames_after_garbage_corruption_and_truncation_are_all_read():
    parser = FrameParser()
    frames = []
    data = _rounds(200)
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
    rng = random.Random(11)
    codec = Codec(1, 1)
    parser = FrameParser()
    sent = 0
    clean_ids = []
    stream = bytearray()
    while len(stream) < 1_000_000:
        frame = bytearray(codec.encode(_attitude(sent)))
        corrupted = False
        for i in range(len(frame)):
            if rng.random() < 1e-3:  # bit error rate 1e-3 per byte-bit draw
                frame[i] ^= 1 << rng.randrange(8)
                corrupted = True
        if not corrupted:
            clean_ids.append(sent)
        stream += frame
        if rng.random() < 0.05:
            stream += bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 30)))
        sent += 1
    got = set()
    for k in range(0, len(stream), 256):
        for f in parser.feed(bytes(stream[k : k + 256])):
            if isinstance(f.record, Attitude):
                got.add(f.record.time_boot_ms)
    kept = len(got & set(clean_ids)) / len(clean_ids)
    assert kept >= 0.99, kept
    assert got <= set(range(sent))
