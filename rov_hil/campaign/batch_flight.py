"""Thousands of vehicles flown side by side: the batch form of the survey and the programmes.

The survey is the onboard autopilot's AUTO mode (rov_hil.control.autopilot: line-of-sight
guidance on the course over ground with the measured crab angle, the PD heading and depth
laws with their boundary layer and deadzone, differential mixing) written on (N,) arrays.
It is the autopilot's PD steering path (`steer_timed = auto_steer_timed = 0`; the timed
steering is not batched; `auto_full_thrust` is followed), and every vehicle flies behind its
own relay bank (RelayBankBatch: RelayBank's
sigma-delta time-proportioning at its fixed cycle, without a switching budget) with its own
thrust law and coefficients (BatchPlant). Navigation is the true state at the autopilot's
50 Hz (ideal sensors); the depth rate is the filtered difference the board uses. A test
flies one vehicle through the real Autopilot and RelayBank and compares the metrics.

Open-loop programmes are relay levels against time, forced on the relay bank as a
replayed log is, so contacts follow after the switch delay.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rov_hil.control.autopilot import MAX_SURGE_M_S, AutopilotParams
from rov_hil.control.mission import Mission
from rov_hil.model.batch_chain import BatchPlant, RelayBankBatch, ned_velocity, yaw_of
from rov_hil.model.batch_kernel import run_chain, supported
from rov_hil.model.programmes import Programme
from rov_hil.model.simulator import initial_state
from rov_hil.model.vehicle import Vehicle

CONTROL_DT_S = 0.02  # the autopilot's rate (the 50 Hz telemetry it is fed)
# Autopilot._drift_angle learns the crab angle only above this ground speed (making way)
DRIFT_MIN_SPEED_M_S = 0.3
DEPTH_RATE_TAU_S = 0.3  # rov_hil.control.navigation.Navigator's depth-rate filter


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _params_arrays(params: Sequence[AutopilotParams]) -> dict[str, np.ndarray]:
    names = AutopilotParams.__dataclass_fields__
    return {k: np.array([getattr(p, k) for p in params], dtype=float) for k in names}


class _PidBatch:
    """rov_hil.control.pid.Pid on arrays: boundary layer, clamped integral, output deadzone."""

    def __init__(self, kp, ki, kd, boundary, deadzone, limit: float = 1.0, integral_limit: float = 0.3):
        self.kp, self.ki, self.kd, self.boundary, self.deadzone = kp, ki, kd, boundary, deadzone
        self.limit, self.integral_limit = limit, integral_limit
        self.integral = np.zeros_like(kp)
        self.last_t = np.full_like(kp, np.nan)

    def take(self, index):
        for k in ("kp", "ki", "kd", "boundary", "deadzone", "integral", "last_t"):
            setattr(self, k, getattr(self, k)[index])

    def update(self, t_s: float, error: np.ndarray, rate: np.ndarray) -> np.ndarray:
        dt = np.where(np.isnan(self.last_t), 0.0, np.clip(t_s - self.last_t, 0.0, 0.5))
        self.last_t[...] = t_s
        shaped = np.where(np.abs(error) <= self.boundary, 0.0, error - np.sign(error) * self.boundary)
        has_i = self.ki > 0
        if has_i.any():
            cap = np.where(has_i, self.integral_limit / np.where(has_i, self.ki, 1.0), 0.0)
            self.integral = np.where(has_i, np.clip(self.integral + error * dt, -cap, cap), 0.0)
        out = self.kp * shaped + self.ki * self.integral + self.kd * rate
        out = np.where(np.abs(out) < self.deadzone, 0.0, out)
        return np.clip(out, -self.limit, self.limit)


def _mix(surge: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    surge = np.clip(surge, -1.0, 1.0)
    yaw = np.clip(yaw, -1.0, 1.0)
    room = 1.0 - np.abs(yaw)
    surge = np.clip(surge, -room, room)
    return surge + yaw, surge - yaw


@dataclass
class SurveyBatchResult:
    """Per-vehicle survey metrics, as rov_hil.sim.manoeuvres measures one survey."""

    cross_track_rmse_m: np.ndarray
    max_cross_track_m: np.ndarray
    depth_rmse_m: np.ndarray
    survey_time_s: np.ndarray  # inf where the survey did not finish
    finished: np.ndarray
    relay_switches_per_min: np.ndarray
    simulated_s: np.ndarray
    vehicle_steps: int


def fly_survey_batch(
    vehicles: Sequence[Vehicle],
    params: Sequence[AutopilotParams],
    mission: Mission,
    duration_s: float = 240.0,
    dt_s: float = 0.005,
    start_depth_m: float = 1.0,
    kernel: str = "numpy",
) -> SurveyBatchResult:
    """Fly the lawnmower `mission` in AUTO with N vehicles / controller settings at once.

    Vehicles that finish leave the batch (their metrics are complete), so a batch costs
    what its slowest vehicle flies, not N times the duration. kernel: "numpy", or
    "compiled" for rov_hil.model.batch_kernel (numba; the same steps, several times faster).
    """
    n = len(vehicles)
    if len(params) != n:
        raise ValueError(f"{len(params)} controller settings for {n} vehicles")
    if any(getattr(p, "auto_steer_timed", 0.0) >= 0.5 for p in params):
        raise ValueError("the batch survey flies AUTO's PD steering (auto_steer_timed = 0), not the timed steering")
    plant = BatchPlant(list(vehicles))
    relays = RelayBankBatch(plant.alloc.shape[1], n, min_dwell_s=plant.min_dwell_s, switch_delay_s=plant.switch_delay_s)
    compiled = kernel == "compiled"
    if compiled:
        why = supported(plant.params)
        if why is not None:
            raise ValueError(f"kernel 'compiled': {why}")
    P = _params_arrays(params)
    heading_pid = _PidBatch(
        P["heading_kp"], P["heading_ki"], P["heading_kd"], P["heading_boundary_rad"], P["heading_deadzone"]
    )
    depth_pid = _PidBatch(P["depth_kp"], P["depth_ki"], P["depth_kd"], P["depth_boundary_m"], P["depth_deadzone"])
    wn = np.array([w.north_m for w in mission.waypoints])
    we = np.array([w.east_m for w in mission.waypoints])
    wd = np.array([w.depth_m for w in mission.waypoints])
    wspeed = np.array([w.speed_m_s for w in mission.waypoints])
    wacc = np.array([w.acceptance_radius_m for w in mission.waypoints])
    nw = len(wn)
    x = np.tile(np.array(initial_state((0.0, 0.0, start_depth_m)))[:, None], (1, n))
    # per-column state of the vehicles still flying (columns follow `alive`)
    S = {
        "alive": np.arange(n),
        "k": np.zeros(n, dtype=int),
        "drift": np.zeros(n),
        "depth_f": x[2].copy(),
        "depth_rate": np.zeros(n),
        "xte_sq": np.zeros(n),
        "xte_max": np.zeros(n),
        "dep_sq": np.zeros(n),
        "samples": np.zeros(n),
        "done_t": np.full(n, np.inf),
        "pos_kp": P["pos_kp"],
        "drift_filter": P["drift_filter_s"],
        "lookahead": P["los_lookahead_m"],
        "full_thrust": P.get("auto_full_thrust", np.zeros(n)) >= 0.5,
    }
    out = {key: np.zeros(n) for key in ("xte_sq", "xte_max", "dep_sq", "samples", "switches")}
    out["done_t"] = np.full(n, np.inf)

    def flush(cols: np.ndarray) -> None:
        idx = S["alive"][cols]
        for key in ("xte_sq", "xte_max", "dep_sq", "samples", "done_t"):
            out[key][idx] = S[key][cols]
        out["switches"][idx] = relays.switches[:, cols].sum(axis=0)

    every = max(1, int(round(CONTROL_DT_S / dt_s)))
    steps = int(round(duration_s / dt_s))
    demands = np.zeros((3, n))
    vehicle_steps = 0
    for i in range(steps + 1):
        t = i * dt_s
        if i % every == 0:
            north, east, down = x[0], x[1], x[2]
            yaw = yaw_of(x)
            if i > 0:
                raw = (down - S["depth_f"]) / (every * dt_s)
                S["depth_rate"] += min(1.0, every * dt_s / DEPTH_RATE_TAU_S) * (raw - S["depth_rate"])
            S["depth_f"] = down.copy()
            vn, ve = ned_velocity(x)
            k = S["k"]
            # waypoint bookkeeping (Autopilot._auto), repeated until no vehicle changes leg
            for _ in range(nw + 1):
                first = k == 0
                reach = first & (np.hypot(wn[0] - north, we[0] - east) < wacc[0])
                ka = np.clip(k, 1, nw - 1)
                a_n, a_e, b_n, b_e = wn[ka - 1], we[ka - 1], wn[ka], we[ka]
                alpha = np.arctan2(b_e - a_e, b_n - a_n)
                length = np.hypot(b_e - a_e, b_n - a_n)
                rn, re = north - a_n, east - a_e
                along = rn * np.cos(alpha) + re * np.sin(alpha)
                end_leg = ~first & (k < nw) & (along >= length - wacc[ka] * 0.5)
                advance = reach | end_leg
                if not advance.any():
                    break
                finishing = end_leg & (k + 1 >= nw)
                S["done_t"] = np.where(finishing & np.isinf(S["done_t"]), t, S["done_t"])
                k = np.where(advance, np.minimum(k + 1, nw), k)
            S["k"] = k
            cross = -rn * np.sin(alpha) + re * np.cos(alpha)
            on_leg = (k >= 1) & (k < nw)
            # the survey's errors, as survey_errors measures them on the 50 Hz track
            S["xte_sq"] += np.where(on_leg, cross * cross, 0.0)
            S["xte_max"] = np.maximum(S["xte_max"], np.where(on_leg, np.abs(cross), 0.0))
            S["dep_sq"] += np.where(on_leg, (down - wd[ka]) ** 2, 0.0)
            S["samples"] += on_leg
            # guidance: LOS on the course over ground minus the filtered crab angle
            raw_drift = np.clip(_wrap(np.arctan2(ve, vn) - yaw), -0.6, 0.6)
            upd = on_leg & (np.hypot(vn, ve) > DRIFT_MIN_SPEED_M_S)
            S["drift"] = np.where(
                upd, S["drift"] + (0.02 / S["drift_filter"]) * _wrap(raw_drift - S["drift"]), S["drift"]
            )
            heading_leg = alpha - np.arctan(cross / S["lookahead"]) - S["drift"]
            remaining = length - along
            speed_leg = np.minimum(1.0, wspeed[ka] / MAX_SURGE_M_S)
            speed_leg = np.where(remaining < 1.0, speed_leg * np.maximum(0.4, remaining), speed_leg)
            speed_leg = np.where(S["full_thrust"], 1.0, speed_leg)  # AUTO's legs at full thrust
            dn0, de0 = wn[0] - north, we[0] - east
            speed_first = np.minimum(min(1.0, wspeed[0] / MAX_SURGE_M_S), S["pos_kp"] * np.hypot(dn0, de0))
            heading = np.where(k == 0, np.arctan2(de0, dn0), heading_leg)
            speed = np.where(k == 0, speed_first, speed_leg)
            depth_target = np.where(k == 0, wd[0], wd[ka])
            # drive to heading: turn on the spot when far off course, PD on the heading error
            err = _wrap(heading - yaw)
            surge = np.where(np.abs(err) < math.radians(60), speed * np.maximum(0.0, np.cos(err)) ** 4, 0.0)
            port, stbd = _mix(surge, heading_pid.update(t, err, -x[12]))
            vertical = depth_pid.update(t, depth_target - down, -S["depth_rate"])
            demands = np.vstack([port, stbd, vertical])
            # vehicles that finished leave the batch, their metrics complete
            fin = k >= nw
            if fin.any() and (fin.all() or fin.sum() >= max(1, len(fin) // 8)):
                flush(np.nonzero(fin)[0])
                keep = np.nonzero(~fin)[0]
                if len(keep) == 0:
                    S["alive"] = keep
                    break
                for key in S:
                    S[key] = S[key][keep]
                heading_pid.take(keep)
                depth_pid.take(keep)
                relays.take(keep)
                plant.take(keep)
                x, demands = x[:, keep], demands[:, keep]
            elif fin.any():
                demands[:2] = np.where(fin, 0.0, demands[:2])  # done: hold depth, drive nowhere
        if i == steps:
            break
        if compiled:
            if i % every == 0:  # the demands hold until the next tick: one kernel call for them
                m = min(every, steps - i)
                x = run_chain(plant, relays, x, demands, i, dt_s, m)
                vehicle_steps += m * x.shape[1]
            continue
        relays.command(t, demands)
        x = plant.step(x, relays.contacts(t), dt_s)
        vehicle_steps += x.shape[1]
    if len(S["alive"]):
        flush(np.arange(len(S["alive"])))
    survey_t = out["done_t"]
    finished = np.isfinite(survey_t)
    flown = np.where(finished, survey_t, duration_s)
    m = out["samples"]
    with np.errstate(invalid="ignore", divide="ignore"):
        rmse = np.where(m > 0, np.sqrt(out["xte_sq"] / np.maximum(m, 1)), np.nan)
        drmse = np.where(m > 0, np.sqrt(out["dep_sq"] / np.maximum(m, 1)), np.nan)
    return SurveyBatchResult(
        rmse,
        np.where(m > 0, out["xte_max"], np.nan),
        drmse,
        survey_t,
        finished,
        out["switches"] / np.maximum(flown, 1e-9) * 60.0,
        flown,
        vehicle_steps,
    )


@dataclass
class ProgrammeBatchResult:
    distance_m: np.ndarray
    mean_speed_m_s: np.ndarray
    max_depth_m: np.ndarray
    final_yaw_deg: np.ndarray
    final_depth_m: np.ndarray
    final_north_m: np.ndarray
    final_east_m: np.ndarray
    simulated_s: np.ndarray
    vehicle_steps: int


def fly_programme_batch(
    vehicles: Sequence[Vehicle],
    programmes: Sequence[Programme],
    duration_s: float,
    dt_s: float = 0.005,
    start_depth_m: float = 1.0,
) -> ProgrammeBatchResult:
    """Fly open-loop relay programmes (one per vehicle, e.g. differently seeded prbs)."""
    n = len(vehicles)
    plant = BatchPlant(list(vehicles))
    relays = RelayBankBatch(plant.alloc.shape[1], n, min_dwell_s=plant.min_dwell_s, switch_delay_s=plant.switch_delay_s)
    x = np.tile(np.array(initial_state((0.0, 0.0, start_depth_m)))[:, None], (1, n))
    steps = int(round(duration_s / dt_s))
    # levels of each distinct programme at every step, then gathered per vehicle
    distinct: dict[int, int] = {}
    progs = []
    for p in programmes:
        if id(p) not in distinct:
            distinct[id(p)] = len(progs)
            progs.append(p)
    which = np.array([distinct[id(p)] for p in programmes])
    t_grid = np.arange(steps) * dt_s
    table = np.array([[p.levels_at(t) for t in t_grid] for p in progs], dtype=float)  # (P, steps, 3)
    distance = np.zeros(n)
    max_depth = x[2].copy()
    last = x[:3].copy()
    every = max(1, int(round(CONTROL_DT_S / dt_s)))
    for i in range(steps):
        t = t_grid[i]
        relays.force(t, table[which, i, :].T)
        x = plant.step(x, relays.contacts(t), dt_s)
        if (i + 1) % every == 0 or i == steps - 1:
            distance += np.hypot(x[0] - last[0], x[1] - last[1])
            last = x[:3].copy()
            np.maximum(max_depth, x[2], out=max_depth)
    sim = np.full(n, steps * dt_s)
    return ProgrammeBatchResult(
        distance,
        distance / np.maximum(sim, 1e-9),
        max_depth,
        np.degrees(yaw_of(x)),
        x[2].copy(),
        x[0].copy(),
        x[1].copy(),
        sim,
        steps * n,
    )


__all__ = ["CONTROL_DT_S", "ProgrammeBatchResult", "SurveyBatchResult", "fly_programme_batch", "fly_survey_batch"]
