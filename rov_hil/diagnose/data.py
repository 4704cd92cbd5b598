"""A flight prepared for diagnosis: measured channels, noise levels, relay history, valid spans.

Everything the fit compares is a Channel (times on the vehicle clock, values, one-sigma noise
estimated from the data itself). What the flight does not carry is listed with a reason, so
the report can say which channels were unavailable instead of failing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rov_hil.core.attitude import ned_to_body, quaternion_from_euler
from rov_hil.diagnose.logcheck import LogQuality, log_quality
from rov_hil.diagnose.servo_timing import (
    GAP_S,
    VELOCITY,
    ServoStream,
    after_lost,
    needed_s,
    on_change,
    place_changes,
    records_were_exact,
)
from rov_hil.errors import UserError
from rov_hil.link.flightlog import Flight, Series, relay_mismatch
from rov_hil.model.vehicle import Vehicle

# channel -> (degree of freedom it speaks for, unit, smallest credible noise figure).
# The floor keeps a quantised or suspiciously clean channel from getting infinite weight.
CHANNELS: dict[str, tuple[str, str, float]] = {
    "north_m": ("surge/sway", "m", 2e-3),
    "east_m": ("surge/sway", "m", 2e-3),
    "depth_m": ("heave", "m", 5e-4),
    "roll_rad": ("roll", "rad", 5e-4),
    "pitch_rad": ("pitch", "rad", 5e-4),
    "yaw_rad": ("yaw", "rad", 5e-4),
    "u_m_s": ("surge", "m/s", 2e-3),
    "v_m_s": ("sway", "m/s", 2e-3),
    "w_m_s": ("heave", "m/s", 2e-3),
    "p_rad_s": ("roll", "rad/s", 5e-4),
    "q_rad_s": ("pitch", "rad/s", 5e-4),
    "r_rad_s": ("yaw", "rad/s", 5e-4),
}
ANGLE_CHANNELS = ("roll_rad", "pitch_rad", "yaw_rad")
# The longest pause [s] of each stream that a segment may span: a longer one cuts the valid spans.
MAX_PAUSE_S = {"ATTITUDE": 0.25, "SERVO_OUTPUT_RAW": GAP_S, "SCALED_PRESSURE2": 0.6, "LOCAL_POSITION_NED": 0.6}
# After a gap in the actuator record the thrust's lag state is unknown (a relay may have
# switched unseen inside it): no segment starts until a lag's memory has died away, four
# time constants of a 0.8 s lag (a pump's slow spin-up, the slowest the blind test draws),
# 2% left. One segment just after a 3.5 s gap otherwise left a right thruster_lag at 10x
# noise in depth. A slower lag (the fit allows 2 s) keeps some memory past this.
ACTUATOR_SETTLE_S = 3.2


@dataclass(frozen=True)
class Stream:
    """How one message stream of the flight bounds the valid spans: its pauses."""

    name: str
    median_step_s: float
    holes: list[tuple[float, float]]  # its pauses longer than pause_s
    pause_s: float  # the longest pause a segment may span (MAX_PAUSE_S, or a coarse stream's own)


@dataclass(frozen=True)
class Channel:
    """One measured quantity: samples on the vehicle clock and its estimated noise."""

    name: str
    t_s: np.ndarray
    values: np.ndarray
    noise: float  # one-sigma, in the channel's unit

    @property
    def is_angle(self) -> bool:
        return self.name in ANGLE_CHANNELS


@dataclass
class FlightData:
    """What a diagnosis needs from one flight."""

    source: str
    channels: dict[str, Channel]
    unavailable: dict[str, str]  # channel -> why it is not compared
    servo_t_s: np.ndarray  # relay level changes as commanded (SERVO_OUTPUT_RAW), vehicle clock
    servo_levels: np.ndarray  # (n, 3)
    supply_t_s: np.ndarray
    supply_V: np.ndarray  # smoothed thruster supply at supply_t_s
    valid_s: list[tuple[float, float]]  # spans with every needed stream present
    notes: list[str] = field(default_factory=list)
    span_s: tuple[float, float] | None = None  # where every needed stream reports, before its pauses
    streams: list[Stream] = field(default_factory=list)  # what cut span_s into valid_s
    has_position: bool = True
    flight: Flight | None = None
    log: LogQuality | None = None  # what the log lost on its way: losses, gaps, reboots, other senders
    servo: ServoStream | None = None  # how the actuator record places the relays' changes

    @property
    def t_start_s(self) -> float:
        return min(a for a, _ in self.valid_s) if self.valid_s else 0.0

    @property
    def t_end_s(self) -> float:
        return max(b for _, b in self.valid_s) if self.valid_s else 0.0


def noise_sigma(values: np.ndarray) -> float:
    """White-noise sigma of a smooth signal plus noise, from robust third differences."""
    if len(values) < 8:
        return 0.0
    d3 = np.diff(values, 3)
    mad = np.median(np.abs(d3 - np.median(d3)))
    return float(1.4826 * mad / np.sqrt(20.0))  # var(d3) = 20 sigma^2 for white noise


def _gaps(t: np.ndarray, max_step_s: float) -> list[tuple[float, float]]:
    if len(t) < 2:
        return []
    d = np.diff(t)
    return [(float(t[i]), float(t[i + 1])) for i in np.nonzero(d > max_step_s)[0]]


def subtract_spans(spans: list[tuple[float, float]], holes: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Spans minus holes (all closed intervals on one clock)."""
    out = spans
    for a, b in holes:
        nxt = []
        for s, e in out:
            if b <= s or a >= e:
                nxt.append((s, e))
                continue
            if a > s:
                nxt.append((s, a))
            if b < e:
                nxt.append((b, e))
        out = nxt
    return [(s, e) for s, e in out if e - s > 0]


def _dedupe(series: Series) -> Series:
    """Drop repeated timestamps (a resent or duplicated record), keeping the first."""
    if len(series) < 2:
        return series
    keep = np.concatenate([[True], np.diff(series.t_s) > 0])
    return Series(series.t_s[keep], series.values[keep], series.names)


def body_velocity(vel_ned: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """Rotate NED velocities (n, 3) into body axes with zyx Euler angles (n, 3)."""
    u, v, w = ned_to_body(vel_ned[:, 0], vel_ned[:, 1], vel_ned[:, 2], euler[:, 0], euler[:, 1], euler[:, 2])
    return np.stack([u, v, w], axis=1)


def check_vehicle(flight: Flight, vehicle: Vehicle) -> None:
    """A one-line UserError when the log's vehicle is not one the vehicle file can describe
    (an ArduSub ROV on ESCs, say), with what a diagnosis would need."""
    why = relay_mismatch(flight, len(vehicle.thrusters))
    if why is None:
        return
    out = flight.outputs
    if out.relays:
        raise UserError(f"{flight.source}: cannot diagnose with {vehicle.name}'s vehicle file: {why}; "
                        "a diagnosis needs the vehicle file of the vehicle that flew")
    thrusters = f"its {len(out.thrusters)} thrusters" if out.thrusters else "its thrusters"
    raise UserError(f"{flight.source}: cannot diagnose with {vehicle.name}'s vehicle file: {why}; a diagnosis "
                    f"would need a vehicle file for it ({thrusters} and their ESC thrust curves: the model knows "
                    f"relay-switched thrusters only) and its outputs logged at every change (here SERVO_OUTPUT_RAW "
                    f"comes at {out.rate_hz:.1f} Hz)")


def prepare(flight: Flight, vehicle: Vehicle) -> FlightData:
    """Turn a Flight into channels, relay history and valid spans; never raises on thin data
    (a UserError when the log is of another kind of vehicle: check_vehicle)."""
    check_vehicle(flight, vehicle)
    notes = list(flight.problems())
    unavailable: dict[str, str] = {}
    att = _dedupe(flight.attitude)
    dep = _dedupe(flight.depth)
    pos = _dedupe(flight.position) if flight.position is not None else None
    srv = _dedupe(flight.servo)
    channels: dict[str, Channel] = {}

    def add(name: str, t: np.ndarray, y: np.ndarray) -> None:
        floor = CHANNELS[name][2]
        clean = y if name != "yaw_rad" else np.unwrap(y)
        channels[name] = Channel(name, t, y, max(noise_sigma(clean), floor))

    if len(att) >= 8:
        for k, name in enumerate(("roll_rad", "pitch_rad", "yaw_rad", "p_rad_s", "q_rad_s", "r_rad_s")):
            add(name, att.t_s, att.values[:, k])
    else:
        for name in ("roll_rad", "pitch_rad", "yaw_rad", "p_rad_s", "q_rad_s", "r_rad_s"):
            unavailable[name] = "no ATTITUDE messages"
    if len(dep) >= 8:
        add("depth_m", dep.t_s, dep.values[:, 0])
    else:
        unavailable["depth_m"] = "no SCALED_PRESSURE2 (external depth sensor)"
    has_position = pos is not None and len(pos) >= 8
    if has_position and len(att) >= 8:
        add("north_m", pos.t_s, pos.values[:, 0])
        add("east_m", pos.t_s, pos.values[:, 1])
        if len(dep) < 8:
            add("depth_m", pos.t_s, pos.values[:, 2])
            unavailable.pop("depth_m", None)
        euler = np.stack([np.interp(pos.t_s, att.t_s, np.unwrap(att.values[:, k]) if k == 2 else att.values[:, k])
                          for k in range(3)], axis=1)
        body = body_velocity(pos.values[:, 3:6], euler)
        for k, name in enumerate(("u_m_s", "v_m_s", "w_m_s")):
            add(name, pos.t_s, body[:, k])
    else:
        has_position = False
        for name in ("north_m", "east_m", "u_m_s", "v_m_s", "w_m_s"):
            unavailable[name] = "no LOCAL_POSITION_NED (external positioning)"

    # A stream without a record at each relay change: the changes placed from the rates.
    stream = None
    if len(srv) >= 3:
        sent_at_changes, rate = on_change(srv.t_s, srv.values)
        noise = {n: c.noise for n, c in channels.items() if n in VELOCITY}
        stream = ServoStream(rate, sent_at_changes, needed_s(vehicle, noise, vehicle.supply_V))
        imu = flight.imu
        accel = {k: (imu.t_s, imu.values[:, k], max(noise_sigma(imu.values[:, k]), 0.005)) for k in range(3)
                 } if len(imu) >= 8 else None
        lost = after_lost(srv.t_s, srv.values) if sent_at_changes else None
        if lost is not None and lost.any():
            # A change whose own record may have been lost: its next record came up to a
            # period late, so it is placed from the rates between the two records kept.
            moved, _, _ = place_changes(srv.t_s, srv.values, {n: channels[n] for n in noise}, vehicle,
                                        vehicle.supply_V, vehicle.switch_delay_s, accel, only=lost)
            srv = Series(moved, srv.values, srv.names)
        if not sent_at_changes:
            moved, located, spreads = place_changes(srv.t_s, srv.values, {n: channels[n] for n in noise}, vehicle,
                                                   vehicle.supply_V, vehicle.switch_delay_s, accel)
            if records_were_exact(srv.t_s, moved, srv.values, located):
                # The relays changed on the stream's own ticks (a firmware that switches
                # them in the loop that reports them): its records were the instants.
                stream = dataclasses.replace(stream, on_change=True)
            else:
                changes = int(np.sum(np.any(np.diff(srv.values, axis=0) != 0, axis=1)))
                srv = Series(moved, srv.values, srv.names)
                stream = ServoStream(rate, False, stream.needed_s, changes, int(located.sum()),
                                     float(np.median(spreads)) if spreads else 0.0)
                notes.append(stream.words())
    # A stream at a fixed rate pauses between its records by design: only a longer silence is a gap.
    servo_pause_s = (MAX_PAUSE_S["SERVO_OUTPUT_RAW"] if stream is None or stream.on_change
                     else max(MAX_PAUSE_S["SERVO_OUTPUT_RAW"], 2.5 / max(stream.rate_hz, 1e-3)))

    # Valid spans: where attitude, relay states and depth all keep arriving.
    spans: list[tuple[float, float]] = []
    span_s = None
    streams: list[Stream] = []
    if len(att) >= 8 and len(srv) >= 1:
        start = max(float(att.t_s[0]), float(srv.t_s[0]))
        end = float(att.t_s[-1])
        if len(dep) >= 8:
            start, end = max(start, float(dep.t_s[0])), min(end, float(dep.t_s[-1]))
        spans = [(start, end)] if end > start else []
        span_s = spans[0] if spans else None
        timed = [("ATTITUDE", att.t_s), ("SERVO_OUTPUT_RAW", srv.t_s)]
        if len(dep) >= 8:
            timed.append(("SCALED_PRESSURE2", dep.t_s))
        if has_position:
            timed.append(("LOCAL_POSITION_NED", pos.t_s))
        for name, t in timed:
            step = float(np.median(np.diff(t))) if len(t) > 1 else float("inf")
            pause = servo_pause_s if name == "SERVO_OUTPUT_RAW" else MAX_PAUSE_S[name]
            streams.append(Stream(name, step, _gaps(t, pause), pause))
        # After a hole in the relay record (or in the whole log) a thruster lag's state is
        # unknown for a while: those holes run on by the settle time.
        settle = {st.name: ACTUATOR_SETTLE_S if st.name == "SERVO_OUTPUT_RAW" else 0.0 for st in streams}
        holes = [(a, b + settle[st.name]) for st in streams for a, b in st.holes]
        holes += [(a, b + ACTUATOR_SETTLE_S) for a, b in flight.gaps]
        holes += [(t - 1.0, t) for t in flight.clock_resets_s]
        spans = subtract_spans(spans, holes)

    # Supply: a running median (one wild SYS_STATUS must not move the thrust), then a 1-minute
    # running mean: thrust goes with (V - deadband), so 0.02 V of reading noise would otherwise
    # pass for a 0.2% thrust-gain effect. A battery's own sag is far slower.
    sup = flight.supply
    if len(sup):
        volts = sup.values[:, 0]
        k = min(7, len(volts) // 2 * 2 + 1)
        pad = np.pad(volts, (k // 2, k // 2), mode="edge")
        med = np.median(np.lib.stride_tricks.sliding_window_view(pad, k), axis=1)
        supply_t, supply_v = sup.t_s, _running_mean(sup.t_s, med, 30.0)
        ok = supply_v > 0.5 * vehicle.supply_V
        if not np.all(ok):
            notes.append("implausible thruster supply readings ignored")
            supply_t, supply_v = supply_t[ok], supply_v[ok]
        if len(supply_t) == 0:
            supply_t, supply_v = np.array([0.0]), np.array([vehicle.supply_V])
    else:
        notes.append(f"no SYS_STATUS: thruster supply taken as the vehicle's {vehicle.supply_V:g} V")
        supply_t, supply_v = np.array([0.0]), np.array([vehicle.supply_V])

    quality = log_quality(flight)
    quality.usable_s = sum(b - a for a, b in spans)
    notes += quality.notes()
    return FlightData(
        source=flight.source,
        channels=channels,
        unavailable=unavailable,
        servo_t_s=srv.t_s,
        servo_levels=srv.values,
        supply_t_s=supply_t,
        supply_V=supply_v,
        valid_s=spans,
        notes=notes,
        has_position=has_position,
        flight=flight,
        span_s=span_s,
        streams=streams,
        log=quality,
        servo=stream,
    )


def why_short(data: FlightData, segments_in: Callable[[list[tuple[float, float]]], int], needed: int) -> str:
    """Which stream cut the usable flight short, in words: too slow, or its pauses (a missing
    one is refused before: rov_hil.diagnose.workflow). segments_in(spans) counts the segments
    the diagnosis fits into spans."""
    if data.span_s is None:
        return "ATTITUDE, SERVO_OUTPUT_RAW and SCALED_PRESSURE2 never report at the same time"
    a, b = data.span_s
    if segments_in([data.span_s]) < needed:
        bounding = [st.name for st in data.streams if st.name != "LOCAL_POSITION_NED"]
        return f"the flight is {b - a:.1f} s long where {', '.join(bounding)} all report"
    # The stream whose pauses alone leave the fewest segments is the one that cut it short.
    worst = min(data.streams, key=lambda st: segments_in(subtract_spans([data.span_s], st.holes)))
    if segments_in(subtract_spans([data.span_s], worst.holes)) >= needed:
        cutters = [st.name for st in data.streams if st.holes]
        return f"pauses of {' and '.join(cutters) or 'the telemetry'} together leave too little between them"
    pause = worst.pause_s
    if worst.median_step_s > pause:
        return (f"{worst.name} comes at {1 / worst.median_step_s:.1f} Hz, too slow: a segment needs one at "
                f"least every {pause:g} s")
    lost = sum(e - s for s, e in worst.holes)
    return f"{worst.name} pauses longer than {pause:g} s {len(worst.holes)} time(s), {lost:.1f} s in all"


def _running_mean(t: np.ndarray, y: np.ndarray, half_window_s: float) -> np.ndarray:
    """Mean of y over [t - h, t + h] at each sample (cumulative sums: O(n))."""
    c = np.concatenate([[0.0], np.cumsum(y)])
    lo = np.searchsorted(t, t - half_window_s, side="left")
    hi = np.searchsorted(t, t + half_window_s, side="right")
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def smoothed_at(ch: Channel, t_s: np.ndarray, half_window_s: float, degree: int = 2,
                breaks_s: np.ndarray | None = None) -> np.ndarray:
    """Local polynomial fit of a channel at each time (noise-reduced initial states).

    Quadratic by default: a straight line through a roll oscillation or a dive's curve would
    bias the start state by more than the noise it removes. `breaks_s` (sorted): instants
    where the signal kinks (a relay switching changes the accelerations at once); a window
    stops at the nearest break either side, since a quadratic through a kink misses the
    value at its centre by many times the noise (a spin reversed 40 ms before a segment's
    start put 33 times the gyro's noise into its start rate).
    """
    y = np.unwrap(ch.values) if ch.name == "yaw_rad" else ch.values
    t = ch.t_s
    out = np.empty(len(t_s))
    a_s, b_s = t_s - half_window_s, t_s + half_window_s
    if breaks_s is not None and len(breaks_s):
        k = np.searchsorted(breaks_s, t_s, side="right")  # breaks_s[k - 1] <= t < breaks_s[k]
        before = breaks_s[np.maximum(k - 1, 0)]
        after = breaks_s[np.minimum(k, len(breaks_s) - 1)]
        a_s = np.where((k > 0) & (before > a_s), before, a_s)
        b_s = np.where((k < len(breaks_s)) & (after < b_s), after, b_s)
    lo = np.searchsorted(t, a_s, side="left")
    hi = np.searchsorted(t, b_s, side="right")
    for i, (a, b) in enumerate(zip(lo, hi)):
        if b - a < degree + 2:
            out[i] = np.interp(t_s[i], t, y)
            continue
        tt, yy = t[a:b] - t_s[i], y[a:b]
        A = np.vander(tt, degree + 1, increasing=True)
        coef, *_ = np.linalg.lstsq(A, yy, rcond=None)
        out[i] = coef[0]
    return out


def quaternion_rows(euler: np.ndarray) -> np.ndarray:
    """(4, n) quaternions from (n, 3) zyx Euler angles."""
    return np.array([quaternion_from_euler(*map(float, e)) for e in euler]).T
