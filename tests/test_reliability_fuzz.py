"""Both ends of the link fed a megabyte of bad bytes: random garbage, truncated frames and
bit errors (a bit error rate of 1e-3). Neither end stops, >= 99 % of the intact frames
that follow the garbage are read, and nothing broken is ever handed on as a message.

The firmware end is the real `python -m rov_hil.firmware_sim` process behind its pty (at 20x, so
the megabyte crosses its paced 115200-baud line in a few seconds), and the compiled firmware
on the emulated board (in real time, so a smaller stream); the ground-station end is
a VehicleLink on a pty whose far end this test writes.
"""

from __future__ import annotations

import random
import threading
import time

import pytest

from rov_hil.link.frame_codec import Codec
from rov_hil.link.fuzz_streams import flip_bits
from rov_hil.link.pty_pair import PtyPair
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.telemetry import Attitude, Heartbeat, OtherMessage, ParamRequestRead, ParamValue, SysStatus

MEGABYTE = 1_000_000
BIT_ERROR_RATE = 1e-3


def bad_stream(make_frame, n_bytes: int, seed: int, garbage=(1, 200)):
    """Rounds of garbage, a truncated frame, a frame with bit errors at the BER; yields
    (chunk, intact_key or None) where intact_key names a frame that arrived unharmed."""
    rng = random.Random(seed)
    total, i = 0, 0
    while total < n_bytes:
        junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(*garbage)))
        if rng.random() < 0.3:
            cut = make_frame(-1 - i)
            junk += cut[: rng.randint(2, len(cut) - 1)]  # a frame cut short
        frame, hit = flip_bits(make_frame(i), rng, BIT_ERROR_RATE)
        yield junk, None
        yield frame, (None if hit else i)
        total += len(junk) + len(frame)
        i += 1


# The board runs in real time: a megabyte would take 95 s of its 115200-baud line, so it is
# fed 150 kB (the same stream's first 15 %, every kind of damage in it), with the counts scaled.
@pytest.mark.parametrize("target, n_bytes", [("firmware_sim", MEGABYTE), ("board", 150_000)],
                         ids=["firmware_sim", "board"], indirect=["target"])
def test_the_firmware_fed_a_megabyte_of_bad_bytes_keeps_answering_the_intact_requests(target, n_bytes):
    codec = Codec(255, 190)
    with target.link(speed=20.0) as (sim, link):
        speed = sim.speed
        share = n_bytes / MEGABYTE
        n_params = len(link.param_list())
        link.poll(0.1)  # the list's replies, kept for the next poll: not counted below
        intact: list[int] = []
        replies = 0
        sent = 0
        # The firmware takes bytes at its line's pace (11,520 B per vehicle second); writing
        # at about that rate keeps its receive queue short and the test honest about time.
        rate = 11_520 * speed * 0.9
        t0 = time.monotonic()
        for chunk, key in bad_stream(lambda i: codec.encode(ParamRequestRead("", abs(i) % n_params, 1, 1)),
                                     n_bytes, seed=3, garbage=(50, 400)):
            link.port.write(chunk)
            sent += len(chunk)
            if key is not None:
                intact.append(key)
            lag = sent / rate - (time.monotonic() - t0)
            frames = link.poll(max(0.0, lag))
            replies += sum(isinstance(f.record, ParamValue) for f in frames)
        deadline = time.monotonic() + 3.0
        status = None
        while time.monotonic() < deadline and replies < len(intact):
            for f in link.poll(0.05):
                replies += isinstance(f.record, ParamValue)
                status = f.record if isinstance(f.record, SysStatus) else status
        assert sim.alive, sim.last_error()
        assert link.param_get("FS_GCS_TIMEOUT").value == 5.0  # still answering after all that
        print(f"{sent} bytes, {len(intact)} intact requests, {replies} answered")
        assert len(intact) > 2000 * share
        assert replies >= 0.99 * len(intact)
        assert replies <= len(intact) + 2  # a damaged request is never taken for a real one
        frames = link.wait_for(lambda f: isinstance(f.record, SysStatus), 2.0)
        assert frames is not None and frames.record.errors_comm > 1000 * share  # what it dropped, it counts


def test_the_ground_station_fed_a_megabyte_of_bad_bytes_keeps_reading_the_intact_frames():
    codec = Codec(1, 1)
    heartbeat = codec.encode(Heartbeat(12, 0, 1, 19, 3))

    def frame(i: int) -> bytes:
        if i < 0:
            return heartbeat
        return codec.encode(Attitude(i, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0))

    stream = list(bad_stream(frame, MEGABYTE, seed=5))
    intact = {key for _, key in stream if key is not None}
    with PtyPair() as pty:
        link = VehicleLink.open(pty.path, 115200, heartbeat_period_s=None)
        done = threading.Event()

        def far_end():
            for chunk, _ in stream:
                view = memoryview(chunk)
                while view:
                    n = pty.write_master(bytes(view))
                    view = view[n:]
                    if not n:
                        time.sleep(0.0005)
            done.set()

        writer = threading.Thread(target=far_end)
        writer.start()
        got, others = set(), []
        try:
            quiet_since = None
            while True:
                frames = link.poll(0.02)
                for f in frames:
                    if isinstance(f.record, Attitude):
                        got.add(f.record.time_boot_ms)
                    elif not isinstance(f.record, Heartbeat):
                        others.append(f.record)
                if done.is_set() and not frames:
                    quiet_since = quiet_since or time.monotonic()
                    if time.monotonic() - quiet_since > 0.3:
                        break
                else:
                    quiet_since = None
        finally:
            writer.join()
            h = link.health()
            link.close()
    kept = len(got & intact) / len(intact)
    print(f"{len(intact)} intact ATTITUDE, kept {kept:.4f}; {h.bad_bytes} bad bytes, {h.crc_errors} bad frames")
    assert kept >= 0.99
    assert got <= set(range(len(stream)))  # nothing invented (ids are frame numbers)
    assert not any(isinstance(r, OtherMessage) for r in others), others[:3]
    assert h.connected and h.bad_bytes > 100_000 and h.crc_errors > 100
