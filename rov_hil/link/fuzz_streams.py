"""Byte streams that attack a MAVLink parser, shared by the robustness tests and bench.

rounds_stream: the reliability issue's construction (garbage + HEARTBEAT + corrupted frame
+ truncated frame + intact ATTITUDE, n times). ber_stream: ATTITUDE frames through a line
with a bit error rate, with bursts of garbage between some of them.
"""

from __future__ import annotations

import random

from rov_hil.link.frame_codec import Codec
from rov_hil.telemetry import Attitude, Heartbeat

SUB_HEARTBEAT = Heartbeat(12, 0, 129, 19, 4)


def attitude(i: int) -> Attitude:
    """An ATTITUDE whose time_boot_ms is its serial number (what a reader can count)."""
    return Attitude(i, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03)


def rounds_stream(n: int, seed: int = 7) -> bytes:
    """n rounds of 1-40 random bytes, HEARTBEAT, an ATTITUDE with one flipped bit, a truncated
    ATTITUDE and the intact ATTITUDE number i (time_boot_ms = i, 0 <= i < n)."""
    rng = random.Random(seed)
    codec = Codec(1, 1)
    stream = bytearray()
    for i in range(n):
        stream += bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 40)))
        stream += codec.encode(SUB_HEARTBEAT)
        bad = bytearray(codec.encode(attitude(10_000 + i)))
        bad[rng.randrange(10, len(bad))] ^= 1 << rng.randrange(8)
        stream += bad
        stream += codec.encode(attitude(20_000 + i))[: rng.randint(3, 20)]
        stream += codec.encode(attitude(i))
    return bytes(stream)


def flip_bits(frame: bytes, rng: random.Random, bit_error_rate: float = 1e-3) -> tuple[bytes, bool]:
    """Each bit of frame flipped with probability bit_error_rate: (bytes, whether any was)."""
    out = bytearray(frame)
    hit = False
    for i in range(len(out)):
        for b in range(8):
            if rng.random() < bit_error_rate:
                out[i] ^= 1 << b
                hit = True
    return bytes(out), hit


def ber_stream(megabytes: float, seed: int = 11, bit_error_rate: float = 1e-3) -> tuple[bytes, set[int], int]:
    """ATTITUDE frames (numbered from 0) with every bit flipped at bit_error_rate, and 1-30
    random bytes after 5 % of them: (stream, numbers of the frames left intact, frames sent)."""
    rng = random.Random(seed)
    codec = Codec(1, 1)
    stream = bytearray()
    clean: set[int] = set()
    sent = 0
    while len(stream) < megabytes * 1_000_000:
        frame, hit = flip_bits(codec.encode(attitude(sent)), rng, bit_error_rate)
        if not hit:
            clean.add(sent)
        stream += frame
        if rng.random() < 0.05:
            stream += bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 30)))
        sent += 1
    return bytes(stream), clean, sent
