"""What a flight's log lost on its way to the ground, in numbers and in words.

A real log loses records at random (a noisy tether modem), has gaps, holds two flights when
the board rebooted in the pool, and carries other senders' messages (a ground station, a
companion computer, another vehicle). The diagnosis fits around all of it (the segments
tile only the spans where every stream kept arriving) and says how much was lost; this
module counts it. A stream's expected count comes from its own median interval over the
stretches it ran (its gaps excluded), so a record lost at random shows as a missing tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rov_hil.link.flightlog import Flight, Series

# stream -> the Flight series that carries it
STREAMS = {"ATTITUDE": "attitude", "SCALED_IMU": "imu", "SCALED_PRESSURE2": "depth",
           "LOCAL_POSITION_NED": "position", "SERVO_OUTPUT_RAW": "servo"}
GAP_FACTOR = 10.0  # an interval this many times a stream's median is a gap, not a lost record


def clock_words(t_s: float) -> str:
    """'3:00': minutes and seconds of a time on the flight's clock."""
    t = max(float(t_s), 0.0)
    m, s = divmod(int(round(t)), 60)
    return f"{m}:{s:02d}"


@dataclass(frozen=True)
class StreamLoss:
    """One stream's records: received, and expected from its own rate outside its gaps."""

    name: str
    received: int
    expected: int
    rate_hz: float

    @property
    def lost(self) -> int:
        return max(self.expected - self.received, 0)

    @property
    def fraction(self) -> float:
        return self.lost / self.expected if self.expected else 0.0


@dataclass
class LogQuality:
    """The log as received: losses per stream, gaps, reboots, the other senders on the link."""

    vehicle: tuple[int, int]
    streams: dict[str, StreamLoss]
    gaps: list[tuple[float, float]]  # vehicle clock
    reboots: list[float]  # where the vehicle clock started again
    others: dict[str, tuple[str, int]] = field(default_factory=dict)  # "2/1" -> (its type, frames): ignored
    t0_s: float = 0.0  # the flight's first record (what "3:00" counts from)
    span_s: float = 0.0
    usable_s: float = 0.0  # inside the valid spans (set by data.prepare)

    def notes(self) -> list[str]:
        out = []
        lost = [s for s in self.streams.values() if s.fraction >= 0.005]
        if lost:
            out.append("records lost at random: " + ", ".join(
                f"{s.name} {100 * s.fraction:.1f}% ({s.lost} of {s.expected})" for s in lost)
                + "; the fit uses the records that arrived")
        if self.reboots:
            at = ", ".join(clock_words(t - self.t0_s) for t in self.reboots)
            out.append(f"the board rebooted at {at} (its clock started again): the {len(self.reboots) + 1} "
                       "flights of the file are diagnosed together")
        if self.others:
            out.append(f"several senders on the link: the vehicle's messages only (system {self.vehicle[0]}, "
                       f"component {self.vehicle[1]}); ignored: "
                       + ", ".join(f"{who} ({kind + ', ' if kind else ''}{n} frames)"
                                   for who, (kind, n) in self.others.items()))
        if lost or self.gaps or self.reboots:
            out.append(f"usable flight: {self.usable_s:.0f} s of {self.span_s:.0f} s (gaps, reboots and the "
                       "segments' edges cut the rest)")
        return out

    def as_json(self) -> dict:
        return {
            "vehicle": list(self.vehicle),
            "streams": {n: {"received": s.received, "expected": s.expected, "lost": s.lost,
                            "rate_hz": round(s.rate_hz, 3)} for n, s in self.streams.items()},
            "gaps_s": [[round(a, 3), round(b, 3)] for a, b in self.gaps],
            "reboots_s": [round(t, 3) for t in self.reboots],
            "other_senders": {who: {"type": kind, "frames": n} for who, (kind, n) in self.others.items()},
            "span_s": round(self.span_s, 2),
            "usable_s": round(self.usable_s, 2),
        }


def stream_loss(name: str, series: Series) -> StreamLoss | None:
    if series is None or len(series) < 8:
        return None
    d = np.diff(series.t_s)
    d = d[d > 0]
    if len(d) == 0:
        return None
    step = float(np.median(d))
    runs = d[d <= GAP_FACTOR * step]  # the intervals outside the stream's gaps
    expected = int(round(float(np.sum(runs)) / step)) + 1 + int(np.sum(d > GAP_FACTOR * step))
    return StreamLoss(name, len(series), expected, 1.0 / step)


def log_quality(flight: Flight) -> LogQuality:
    """Losses per stream, gaps, reboots and the other senders of one read flight."""
    streams = {}
    for name, attr in STREAMS.items():
        s = stream_loss(name, getattr(flight, attr))
        if s is not None:
            streams[name] = s
    vehicle = flight.vehicle.key if flight.vehicle is not None else (0, 0)
    others = {f"{s.system}/{s.component}": (s.what if s.heartbeat is not None else "", s.messages)
              for s in sorted(flight.pick.senders, key=lambda s: s.key) if s.key != vehicle}
    t = flight.attitude.t_s
    t0, t1 = (float(t[0]), float(t[-1])) if len(t) else (0.0, 0.0)
    return LogQuality(vehicle, streams, list(flight.gaps), list(flight.clock_resets_s), others, t0, t1 - t0)


__all__ = ["LogQuality", "StreamLoss", "clock_words", "log_quality"]
