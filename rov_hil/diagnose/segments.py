"""Multiple shooting: short segments of a flight, each re-started from the measured state.

All segments of a flight, for every model variant (parameter set) asked for, run as one
`simulate_batch` call: N = variants x segments columns. Restarting every few seconds keeps
drift from smearing the picture: a segment's error is the model's error over that segment.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rov_hil.diagnose.data import CHANNELS, FlightData, body_velocity, quaternion_rows, smoothed_at, why_short
from rov_hil.errors import UserError
from rov_hil.model.effects import EXTRA_FORCE, Effects
from rov_hil.model.force_terms import TERM_INDEX, TERMS, along_speeds, product_term_values, swell_settings
from rov_hil.model.simulator import input_term_names, simulate_batch
from rov_hil.model.thrusters import allocation_matrix, thrust_law
from rov_hil.model.vehicle import Vehicle

DEFAULT_SEGMENT_S = 3.0
DEFAULT_DT_S = 0.02
RATE_CHANNELS = ("p_rad_s", "q_rad_s", "r_rad_s")


@dataclass(frozen=True)
class Variant:
    """One model to replay: a vehicle (plant effects) and a gyro bias (a sensor effect);
    `later`: when the physics changed during the flight, (t_s, vehicle) from t_s on, in
    time order (a segment takes the vehicle in force at its middle)."""

    vehicle: Vehicle
    gyro_bias_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    later: tuple[tuple[float, Vehicle], ...] = ()

    def vehicle_at(self, t_s: float) -> Vehicle:
        out = self.vehicle
        for t, v in self.later:
            if t_s >= t:
                out = v
        return out


@dataclass(frozen=True)
class SegmentPlan:
    """Segment windows on the vehicle clock; the model runs warmup_s before each window."""

    t0_s: np.ndarray
    length_s: float
    warmup_s: float
    dt_s: float
    held_out: np.ndarray  # bool per segment: never used for fitting

    @property
    def steps(self) -> int:
        return int(round(self.length_s / self.dt_s))

    @property
    def warmup_steps(self) -> int:
        return int(round(self.warmup_s / self.dt_s))

    @property
    def train(self) -> np.ndarray:
        return np.nonzero(~self.held_out)[0]

    @property
    def test(self) -> np.ndarray:
        return np.nonzero(self.held_out)[0]


def _segment_starts(spans: list[tuple[float, float]], length_s: float, warmup_s: float) -> list[float]:
    starts = []
    for a, b in spans:
        t = a + warmup_s + 0.2  # margin so the smoothing window of the start state is inside
        while t + length_s <= b - 0.05:
            starts.append(t)
            t += length_s
    return starts


def plan_segments(data: FlightData, *, length_s: float = DEFAULT_SEGMENT_S, dt_s: float = DEFAULT_DT_S,
                  hold_out_every: int = 3, warmup_s: float | None = None) -> SegmentPlan:
    """Tile the valid spans with segments; every hold_out_every-th one is held out."""
    if warmup_s is None:
        # Without external positioning the start velocities are unmeasured, but the per-segment
        # start corrections estimate them (tested as good as a model warm-up, at half the cost).
        warmup_s = 0.0
    starts = _segment_starts(data.valid_s, length_s, warmup_s)
    if len(starts) < 3:
        why = why_short(data, lambda spans: len(_segment_starts(spans, length_s, warmup_s)), 3)
        raise UserError(f"{data.source}: too little usable flight for a diagnosis "
                        f"({sum(b - a for a, b in data.valid_s):.1f} s valid; need 3 segments of {length_s:g} s): "
                        f"{why}")
    idx = np.arange(len(starts))
    held = (idx % hold_out_every) == (hold_out_every - 1)
    return SegmentPlan(np.array(starts), length_s, warmup_s, dt_s, held)


@dataclass(frozen=True)
class Samples:
    """Measured samples of one channel inside a set of segments, located on the step grid."""

    channel: str
    seg: np.ndarray  # local index into the segment subset
    step: np.ndarray  # int step index into the simulated trajectory (warm-up included)
    frac: np.ndarray  # fraction of a step past `step`
    y: np.ndarray
    t_s: np.ndarray


@dataclass
class SegmentSet:
    """A subset of the plan's segments, with everything precomputed for repeated replays."""

    plan: SegmentPlan
    index: np.ndarray  # plan segment numbers
    samples: dict[str, Samples]
    x0: np.ndarray  # (13, S) measured state at the simulation start
    anchor: np.ndarray | None  # (13, S) measured state at the window start (warm-up only)
    volts: np.ndarray  # (steps_total, 3, S) terminal voltage per step
    t_grid0_s: np.ndarray  # (S,) time of simulation step 0
    cache: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.index)

    def truncated(self, horizon_s: float) -> SegmentSet:
        """The same segments compared only over their first horizon_s (a shorter replay)."""
        plan = self.plan
        total = plan.warmup_steps + min(int(round(horizon_s / plan.dt_s)), plan.steps)
        samples = {}
        for name, sm in self.samples.items():
            keep = sm.step < total - 1
            samples[name] = Samples(name, sm.seg[keep], sm.step[keep], sm.frac[keep], sm.y[keep], sm.t_s[keep])
        return SegmentSet(plan, self.index, samples, self.x0, self.anchor, self.volts[:total], self.t_grid0_s)


def _us(t_s) -> np.ndarray:
    return np.rint(np.asarray(t_s, dtype=float) * 1e6).astype(np.int64)


def _level_integrals(data: FlightData, delay_s: float):
    """Running integrals of the contacts' positive and negative levels, on an integer
    microsecond clock: a change stamped t reaches the contacts at exactly t + delay_s, and
    a window starting between a command and its contacts sees the contacts where they were."""
    t = _us(data.servo_t_s) + int(_us(delay_s))
    lv = data.servo_levels
    pos, neg = np.maximum(lv, 0.0), np.maximum(-lv, 0.0)
    dt = np.diff(t).astype(float)
    ipos = np.concatenate([np.zeros((1, 3)), np.cumsum(pos[:-1] * dt[:, None], axis=0)])
    ineg = np.concatenate([np.zeros((1, 3)), np.cumsum(neg[:-1] * dt[:, None], axis=0)])

    def integral(times_us: np.ndarray):
        """Level-microseconds up to each (integer microsecond) time."""
        j = np.clip(np.searchsorted(t, times_us, side="right") - 1, 0, None)
        before = times_us < t[0]
        dtt = np.where(before, 0, times_us - t[j]).astype(float)[..., None]
        return ipos[j] + pos[j] * dtt, ineg[j] + neg[j] * dtt

    return integral


def voltage_grid(data: FlightData, t_start_s: np.ndarray, steps: int, dt_s: float, vehicle: Vehicle) -> np.ndarray:
    """Per-step terminal voltages (steps, 3, S) from the relay history, contacts delayed.

    A relay that switches inside a step gets the voltage whose thrust equals the step's mean
    thrust, so a coarse step does not move every switching instant onto its grid. The step
    edges and the switching instants are integer microseconds (no float slip).
    """
    integral = _level_integrals(data, vehicle.switch_delay_s)
    dt_us = int(_us(dt_s))
    edges_us = _us(t_start_s)[None, :] + dt_us * np.arange(steps + 1, dtype=np.int64)[:, None]  # (steps+1, S)
    ip, ineg = integral(edges_us)
    fpos = np.diff(ip, axis=0) / dt_us  # (steps, S, 3)
    fneg = np.diff(ineg, axis=0) / dt_us
    net = np.clip(fpos - fneg, -1.0, 1.0)
    mid = 0.5 * (edges_us[1:] + edges_us[:-1]) / 1e6
    supply = np.interp(mid, data.supply_t_s, data.supply_V)[..., None]
    v0 = vehicle.deadband_V
    mag = np.where(np.abs(net) > 1e-9, v0 + np.abs(net) * (supply - v0), 0.0)
    return np.transpose(np.sign(net) * mag, (0, 2, 1)).copy()


def relay_kinks_s(data: FlightData, switch_delay_s: float) -> np.ndarray:
    """When the thrust steps: each relay level change of the record, after the contacts close."""
    levels = data.servo_levels
    if len(levels) < 2:
        return np.zeros(0)
    moved = np.any(levels[1:] != levels[:-1], axis=1)
    return data.servo_t_s[1:][moved] + switch_delay_s


def measured_states(data: FlightData, t_s: np.ndarray, vehicle_switch_delay_s: float = 0.0) -> np.ndarray:
    """(13, S) model states from smoothed measurements; unmeasured velocities start at rest."""
    ch = data.channels
    n = len(t_s)
    kinks = relay_kinks_s(data, vehicle_switch_delay_s)
    euler = np.stack([smoothed_at(ch[c], t_s, 0.15) for c in ("roll_rad", "pitch_rad", "yaw_rad")], axis=1)
    # The velocities kink where a relay switches: their windows stop there (smoothed_at).
    rates = np.stack([smoothed_at(ch[c], t_s, 0.15, breaks_s=kinks) for c in RATE_CHANNELS], axis=0)
    x = np.zeros((13, n))
    x[3:7] = quaternion_rows(euler)
    x[10:13] = rates
    if "depth_m" in ch:
        x[2] = smoothed_at(ch["depth_m"], t_s, 0.35)
    if data.has_position:
        x[0] = smoothed_at(ch["north_m"], t_s, 0.25)
        x[1] = smoothed_at(ch["east_m"], t_s, 0.25)
        x[7] = smoothed_at(ch["u_m_s"], t_s, 0.25, breaks_s=kinks)
        x[8] = smoothed_at(ch["v_m_s"], t_s, 0.25, breaks_s=kinks)
        x[9] = smoothed_at(ch["w_m_s"], t_s, 0.25, breaks_s=kinks)
    elif "depth_m" in ch:
        # Heave velocity from the depth rate: the one velocity the pressure sensor gives.
        d = ch["depth_m"]
        h = 0.4
        rate = (np.interp(t_s + h, d.t_s, d.values) - np.interp(t_s - h, d.t_s, d.values)) / (2 * h)
        vel_ned = np.stack([np.zeros(n), np.zeros(n), rate], axis=1)
        x[7:10] = body_velocity(vel_ned, euler).T * np.array([[0.0], [0.0], [1.0]])
    return x


def segment_set(data: FlightData, plan: SegmentPlan, index: Sequence[int], vehicle: Vehicle) -> SegmentSet:
    """Precompute samples, start states and voltages of the chosen segments."""
    index = np.asarray(index, dtype=int)
    t0 = plan.t0_s[index]
    t_sim0 = t0 - plan.warmup_s
    w, steps = plan.warmup_steps, plan.steps
    total = w + steps
    samples: dict[str, Samples] = {}
    for name, ch in data.channels.items():
        segs, steps_i, fracs, ys, ts = [], [], [], [], []
        for k, ts0 in enumerate(t0):
            a = np.searchsorted(ch.t_s, ts0 + 1e-9, side="left")
            b = np.searchsorted(ch.t_s, ts0 + plan.length_s - 1e-9, side="right")
            tt = ch.t_s[a:b]
            pos = (tt - t_sim0[k]) / plan.dt_s
            i0 = np.clip(np.floor(pos).astype(int), 0, total - 1)
            segs.append(np.full(len(tt), k))
            steps_i.append(i0)
            fracs.append(pos - i0)
            ys.append(ch.values[a:b])
            ts.append(tt)
        samples[name] = Samples(name, np.concatenate(segs), np.concatenate(steps_i), np.concatenate(fracs),
                                np.concatenate(ys), np.concatenate(ts))
    x0 = measured_states(data, t_sim0, vehicle.switch_delay_s)
    anchor = measured_states(data, t0, vehicle.switch_delay_s) if w > 0 else None
    volts = voltage_grid(data, t_sim0, total, plan.dt_s, vehicle)
    return SegmentSet(plan, index, samples, x0, anchor, volts, t_sim0)


_NO_LAG_CACHE: dict[int, tuple[Vehicle, Vehicle]] = {}


def _without_lag(vehicle: Vehicle) -> Vehicle:
    """The vehicle with its thrust lag removed (the lag is then applied to the voltages)."""
    hit = _NO_LAG_CACHE.get(id(vehicle))
    if hit is not None and hit[0] is vehicle:
        return hit[1]
    values = {k: dict(v) for k, v in vehicle.effects.values.items() if k != "thruster_lag"}
    out = dataclasses.replace(vehicle, effects=Effects(values))
    if len(_NO_LAG_CACHE) > 4096:
        _NO_LAG_CACHE.clear()
    _NO_LAG_CACHE[id(vehicle)] = (vehicle, out)
    return out


def lagged_voltages(data: FlightData, sset: SegmentSet, vehicle: Vehicle) -> np.ndarray:
    """Voltages (steps, 3, S) whose thrust is the step mean of the lagged thrust.

    The thrust follows its relay target through a first-order lag; the mean over each step
    is exact for a target held over the step (as the simulators apply it), so the coarse
    replay step adds no lead. The filter starts well before the segment so the thrust state
    at its start is right (a segment replayed alone would start its lag from zero).
    """
    tc = vehicle.effects.get("thruster_lag", "time_constant_s")
    dt = sset.plan.dt_s
    total = sset.volts.shape[0]
    pre = int(min(8.0 * tc, 20.0) / dt) + 1
    grid = voltage_grid(data, sset.t_grid0_s - pre * dt, pre + total, dt, vehicle)  # (pre+total, 3, S)
    law = thrust_law(vehicle)
    target = law.thrust_N_array(np.transpose(grid, (0, 2, 1)))  # (steps, S, 3)
    decay = np.exp(-dt / tc)
    mean_gain = tc / dt * (1.0 - decay)
    thrust = target[0].copy()
    mean = np.empty((total,) + thrust.shape)
    for i in range(1, pre + total):
        if i >= pre:
            mean[i - pre] = target[i] + (thrust - target[i]) * mean_gain
        thrust = target[i] + (thrust - target[i]) * decay
    # Back to the voltage the lag-free thrust law turns into that thrust.
    gains = np.asarray(law.gains)[None, None, :]
    scale = law.k_N_per_V * gains * np.where(mean < 0, law.reverse_ratio, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        mag = np.where(np.abs(mean) > 1e-12, law.deadband_V + np.abs(mean) / scale, 0.0)
    volts = np.sign(mean) * np.nan_to_num(mag)
    return np.transpose(volts, (0, 2, 1)).copy()


def simulate(data: FlightData, sset: SegmentSet, variants: Sequence[Variant],
             offsets: Sequence[np.ndarray | None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Replay every segment of the set under every variant: the states (steps + 1, 13, K * S),
    column k * S + s for variant k and segment s, and each variant's gyro bias (K, 3), which
    sampling.residual_rows adds to the modelled rates.

    offsets[k] (13, S) is added to variant k's state at each window start (the per-segment
    initial-state corrections that multiple shooting estimates alongside the effect).
    """
    K, S = len(variants), sset.n
    plan = sset.plan
    bias = np.array([v.gyro_bias_rad_s for v in variants], dtype=float)  # (K, 3)
    x0 = np.tile(sset.x0, (1, K))
    x0[10:13] -= np.repeat(bias.T, S, axis=1)
    volts = np.tile(sset.volts, (1, 1, K))
    # Each segment's vehicle: the variant's, or the one in force at the segment's middle.
    middle = sset.t_grid0_s + plan.warmup_s + 0.5 * plan.length_s
    columns = [[v.vehicle] * S if not v.later else [v.vehicle_at(t) for t in middle] for v in variants]
    vehicles = []
    lagged: dict[int, np.ndarray] = {}  # the correction columns repeat their base variant's vehicle
    for k, per_segment in enumerate(columns):
        for veh in {id(v): v for v in per_segment}.values():  # each distinct vehicle of the variant once
            if veh.effects.get("thruster_lag", "time_constant_s") > 0:
                if id(veh) not in lagged:
                    lagged[id(veh)] = lagged_voltages(data, sset, veh)
                mine = np.array([c is veh for c in per_segment])
                volts[:, :, k * S + np.nonzero(mine)[0]] = lagged[id(veh)][:, :, mine]
        vehicles.extend(_without_lag(veh) if veh.effects.get("thruster_lag", "time_constant_s") > 0 else veh
                        for veh in per_segment)

    inputs = None
    if any(input_term_names(veh) for v in variants for veh in (v.vehicle, *(w for _, w in v.later))):
        # Each column's own vehicle's (a product term takes its vehicle's current and swell);
        # a vehicle without one of them has no use for it (zeros).
        distinct = {id(veh): veh for v in variants for veh in (v.vehicle, *(w for _, w in v.later))}
        each = {i: segment_inputs(data, sset, veh) for i, veh in distinct.items()}
        names = set().union(*each.values())
        zeros = np.zeros_like(sset.volts[:, 0, :])

        def block(v: Variant, per_segment: list[Vehicle], name: str) -> np.ndarray:
            if not v.later:
                return each[id(v.vehicle)].get(name, zeros)
            return np.stack([each[id(veh)].get(name, zeros)[:, s] for s, veh in enumerate(per_segment)], axis=1)

        inputs = {n: np.concatenate([block(v, ps, n) for v, ps in zip(variants, columns)], axis=1) for n in names}
    off = None
    if offsets is not None and any(o is not None for o in offsets):
        off = np.concatenate([o if o is not None else np.zeros((13, S)) for o in offsets], axis=1)
    w = plan.warmup_steps
    if w > 0:
        warm = simulate_batch(x0, volts[:w], plan.dt_s, vehicles,
                              inputs=None if inputs is None else {k: a[:w] for k, a in inputs.items()})
        x1 = warm[-1].copy()
        # Re-anchor the measured part of the state; keep the model's own velocity estimate.
        anchor = np.tile(sset.anchor, (1, K))
        anchor[10:13] -= np.repeat(bias.T, S, axis=1)
        x1[0:7] = anchor[0:7]
        x1[10:13] = anchor[10:13]
        if off is not None:
            x1 = x1 + off
        main = simulate_batch(x1, volts[w:], plan.dt_s, vehicles,
                              inputs=None if inputs is None else {k: a[w:] for k, a in inputs.items()})
        traj = np.concatenate([warm[:-1], main], axis=0)
    else:
        if off is not None:
            x0 = x0 + off
        traj = simulate_batch(x0, volts, plan.dt_s, vehicles, inputs=inputs)
    return traj, bias


def segment_inputs(data: FlightData, sset: SegmentSet, vehicle: Vehicle) -> dict[str, np.ndarray]:
    """What [effects.extra_force]'s input terms need per replay step (steps, S): the time
    since the flight's start, the supply's sag below the vehicle file's value, and each
    relay's step-mean contact level (from the step-mean voltages); and the product terms the
    vehicle uses, from the measured track at each step (measured_products)."""
    products = [n for n in input_term_names(vehicle) if TERMS[TERM_INDEX[n]].kind == "product"]
    swell = swell_settings(vehicle.effects.values.get(EXTRA_FORCE, {}))
    current = tuple(vehicle.effects.get("current", c) for c in ("north_m_s", "east_m_s", "down_m_s"))
    key = ("inputs", vehicle.supply_V, vehicle.deadband_V) + ((swell, current) if products else ())
    if key in sset.cache:
        return sset.cache[key]
    plan = sset.plan
    steps = sset.volts.shape[0]
    mid = sset.t_grid0_s[None, :] + plan.dt_s * (np.arange(steps)[:, None] + 0.5)
    supply = np.interp(mid, data.supply_t_s, data.supply_V)
    span = np.maximum(supply - vehicle.deadband_V, 1e-9)
    out = {"time_s": mid - data.t_start_s, "supply_sag_V": vehicle.supply_V - supply}
    for k, name in enumerate(("port", "starboard", "vertical")):
        v = sset.volts[:, k, :]
        above_deadband = np.clip((np.abs(v) - vehicle.deadband_V) / span, 0, 1)
        out[f"relay_{name}"] = np.where(np.abs(v) > 0, np.sign(v) * above_deadband, 0.0)
    if products:
        levels = [out[f"relay_{n}"] for n in ("port", "starboard", "vertical")]
        values = measured_products(data, vehicle, mid, levels, swell)
        out.update({TERMS[j].name: a for j, a in values.items()})
    sset.cache[key] = out
    return out


def measured_products(data: FlightData, vehicle: Vehicle, t_s: np.ndarray, levels: list,
                      swell) -> dict[int, np.ndarray]:
    """The product terms of [effects.extra_force] at times t_s from the measured track: the
    water's speed along each thruster (the measured body velocity less the vehicle's current)
    times its level, and the swell at the measured depth; terms whose quantities the flight
    does not measure are left out."""
    ch = data.channels
    shape = np.shape(t_s)
    flat = np.ravel(t_s)

    def at(name: str) -> np.ndarray:
        c = ch[name]
        return np.interp(flat, c.t_s, np.unwrap(c.values) if name == "yaw_rad" else c.values).reshape(shape)

    speeds = None
    if all(n in ch for n in ("u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s")):
        nu = [at(n) for n in ("u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s")]
        fx = vehicle.effects
        cur = np.array([fx.get("current", c) for c in ("north_m_s", "east_m_s", "down_m_s")])
        if np.any(cur):
            euler = np.stack([np.ravel(at(n)) for n in ("roll_rad", "pitch_rad", "yaw_rad")], axis=1)
            body = body_velocity(np.broadcast_to(cur, (len(flat), 3)), euler)
            nu[:3] = [nu[i] - body[:, i].reshape(shape) for i in range(3)]
        speeds = along_speeds(allocation_matrix(vehicle), nu)
    depth = at("depth_m") if "depth_m" in ch else None
    return product_term_values(levels, speeds, t_s - data.t_start_s, depth, swell)


__all__ = [
    "CHANNELS",
    "RATE_CHANNELS",
    "SegmentPlan",
    "SegmentSet",
    "Variant",
    "measured_states",
    "plan_segments",
    "segment_set",
    "simulate",
    "voltage_grid",
]
