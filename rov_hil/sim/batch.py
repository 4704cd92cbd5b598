"""N vehicles flying a closed-loop task at once, each as `hil sim --manoeuvre` flies it alone.

fly_task(task, vehicles, params, seeds=...) sets up, per vehicle, what `hil sim` sets up for
one: the vehicle's relay bank (the synchronous bank with its switching budget, the vertical
thruster's own sigma-delta), the onboard autopilot sized from the budget (or the parameters
given: each vehicle its own vector), the sensor suite with the vehicle's own noise stream
(its seed) at the telemetry plan's rates, and the thrust law, lag and RK4 of its model (a
current per vehicle, if given). rov_hil.sim.batch_loop then flies them tick by tick, the same
law (rov_hil.law) on the same numbers: one vehicle of a batch flies the track of
fly_manoeuvre(task, vehicle, seed=...) step for step, and reports the same metrics.

Vehicles that have finished a survey leave the batch (their metrics are complete), so a
batch costs what its slowest vehicle flies. `hil campaign sweep` and `hil tune` fly their
samples through here.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rov_hil.control.autopilot import AutopilotParams, mission_rows, nav_tuple, params_records
from rov_hil.control.mission import Mission
from rov_hil.core.jit import HAVE_NUMBA, WITHOUT_NUMBA
from rov_hil.core.wear import RELAY_NAMES, WearReport
from rov_hil.law import autopilot as law
from rov_hil.law import navigation
from rov_hil.law.autopilot import Pilot
from rov_hil.law.noise import streams
from rov_hil.law.relays import new_banks
from rov_hil.model import batch_kernel, initial_state
from rov_hil.model.dynamics import plant_params, stack_params
from rov_hil.model.programmes import Programme
from rov_hil.model.relays import configure, vertical_channels
from rov_hil.model.simulator import DEFAULT_DT_S, input_term_names
from rov_hil.model.thrusters import allocation_matrix, lag_factors, thrust_law
from rov_hil.model.vehicle import Vehicle
from rov_hil.sim import batch_loop
from rov_hil.sim.sensors import SensorNoise, TelemetryPlan, gyro_bias
from rov_hil.sim.tasks import TASKS, survey_mission

TICK_S = 0.02  # the autopilot's rate: once per ATTITUDE sample (50 Hz)
START = (0.0, 0.0, 1.0)  # at rest 1 m down, as `hil sim` starts
_DUE = ("ATTITUDE", "SCALED_IMU", "SCALED_PRESSURE2", "LOCAL_POSITION_NED", "SYS_STATUS")  # batch_loop's order
_TASK_IDS = {"survey": batch_loop.SURVEY, "heading_hold": batch_loop.HEADING_HOLD, "depth_hold": batch_loop.DEPTH_HOLD}
_CHUNK_TICKS = 250  # a survey batch looks for finished vehicles every 5 s of flight


@dataclass
class BatchResult:
    """Per-vehicle metrics of a task, by the names fly_manoeuvre gives them (arrays of N)."""

    task: str
    metrics: dict[str, np.ndarray]
    units: dict[str, str]
    wear: list[WearReport]  # each vehicle's relay operations over the measured stretch
    diverged: np.ndarray  # the vehicle's state became non-finite (its figures are NaN)
    simulated_s: np.ndarray
    vehicle_steps: int
    track: np.ndarray | None = None  # (N, ticks, 5): t, north, east, down, yaw, when asked for
    notes: list[str] = field(default_factory=list)

    def metric(self, name: str) -> np.ndarray:
        return self.metrics[name]


def _vehicles(vehicles: Vehicle | Sequence[Vehicle], n: int | None) -> list[Vehicle]:
    if isinstance(vehicles, Vehicle):
        if n is None:
            raise ValueError("a batch of one vehicle type needs its size")
        return [vehicles] * n
    return list(vehicles)


def _distinct(items) -> tuple[list, np.ndarray]:
    """The distinct objects of a list (by identity) and, per item, its index among them."""
    slot: dict[int, int] = {}
    out = []
    for it in items:
        if id(it) not in slot:
            slot[id(it)] = len(out)
            out.append(it)
    return out, np.array([slot[id(it)] for it in items], dtype=int)


def telemetry_due(ticks: int, has_position: bool = True) -> np.ndarray:
    """(ticks, 5): which of batch_loop's messages the telemetry plan sends at each tick."""
    plan = TelemetryPlan(has_position=has_position)
    order = [name for name in plan.rates_hz if name in _DUE]
    if order != [name for name in _DUE if name in plan.rates_hz]:
        raise RuntimeError(f"the telemetry plan's order {order} is not the batch loop's {list(_DUE)}")
    due = np.zeros((ticks, len(_DUE)), dtype=np.bool_)
    for k in range(ticks):
        names = plan.due(round(k * TICK_S * 1e6) / 1e6)
        for i, name in enumerate(_DUE):
            due[k, i] = name in names
    return due


class _Fleet:
    """The per-vehicle arrays of a batch: plant constants, law records, state."""

    def __init__(self, vehicles: list[Vehicle], params: list[AutopilotParams] | None, seeds, noise: SensorNoise,
                 dt_s: float, relay_cycles_s: Sequence[float | None] | None = None) -> None:
        """params None: open loop (relay levels forced), no autopilot, navigation or sensors."""
        n = len(vehicles)
        kinds, which = _distinct(vehicles)
        named = sorted({t for v in kinds for t in input_term_names(v)})
        if named:
            raise ValueError(f"[effects.extra_force] input terms ({', '.join(named)}) are not flown by the batch; "
                             "use a vehicle without them")
        self.alloc = allocation_matrix(kinds[0])
        for v in kinds[1:]:
            if not np.allclose(allocation_matrix(v), self.alloc):
                raise ValueError("a batch must share one thruster layout")
        nthr = self.alloc.shape[1]
        plants = [plant_params(v) for v in kinds]
        stacked = stack_params(plants)
        self.PT = batch_kernel.pack(stacked, len(kinds))[:, which].copy()
        # The batch's effects as the compiled loops take them (rov_hil.model._compiled.rk4_batch):
        # True where some vehicle has one, else None; the extra force's coefficients, or None.
        self.current = True if stacked.has_current else None
        self.tether = True if stacked.has_tether else None
        self.CO = np.ascontiguousarray(np.asarray(stacked.extra_coef)[which]) if stacked.has_extra else None
        laws = [thrust_law(v) for v in kinds]
        self.k = np.array([law_.k_N_per_V for law_ in laws])[which]
        self.dead = np.array([law_.deadband_V for law_ in laws])[which]
        self.ratio = np.array([law_.reverse_ratio for law_ in laws])[which]
        self.gains = np.ascontiguousarray(np.array([law_.gains for law_ in laws])[which].T)
        self.supply = np.array([v.supply_V for v in kinds])[which]
        self.tc = np.array([v.effects.get("thruster_lag", "time_constant_s") for v in kinds])[which]
        factors = np.array([lag_factors(dt_s, tc) for tc in self.tc]).reshape(n, 2)
        self.decay, self.mean_gain = np.ascontiguousarray(factors[:, 0]), np.ascontiguousarray(factors[:, 1])
        self.banks = new_banks(n, nthr)
        for j, v in enumerate(vehicles):
            # as the Simulator sets up its bank (the budget chooses the cycle)
            configure(self.banks, j, mode="synchronous", min_dwell_s=v.min_dwell_s, switch_delay_s=v.switch_delay_s,
                      cycle_s=None if relay_cycles_s is None else relay_cycles_s[j], budget=v.relay_budget)
            vertical_channels(self.banks, j, v)
        self.aps = self.P = self.navs = self.rngs = self.sig = self.bias = None
        if params is not None:
            self.aps = law.new_autopilots(n)
            self.P = params_records(params)
            self.navs = navigation.new_navs(n)
            self.rngs = streams(seeds)
            self.sig = np.tile(np.array(dataclasses.astuple(noise), dtype=float), (n, 1))
            self.bias = np.array([gyro_bias(v) for v in kinds])[which].reshape(n, 3)
        self.X = np.tile(np.array(initial_state(START))[:, None], (1, n))
        self.thrust = np.zeros((nthr, n))
        self.demands = np.zeros((n, nthr))
        self.metrics = np.zeros(n, batch_loop.METRICS_DTYPE)
        self.metrics["outside_last"] = -1
        self.metrics["end_t_s"] = np.nan
        self.alive = np.arange(n)

    PER_VEHICLE = ("PT", "CO", "k", "dead", "ratio", "gains", "supply", "tc", "decay", "mean_gain", "banks", "aps",
                   "P", "navs", "rngs", "sig", "bias", "X", "thrust", "demands", "metrics", "alive")
    COLUMNS = ("PT", "gains", "X", "thrust")  # (rows, N); the rest are (N, ...)

    def keep(self, index: np.ndarray) -> None:
        """Only vehicles `index` fly on."""
        for name in self.PER_VEHICLE:
            a = getattr(self, name)
            if a is not None:
                setattr(self, name, np.ascontiguousarray(a[:, index] if name in self.COLUMNS else a[index]))


def fly_task(task: str, vehicles: Vehicle | Sequence[Vehicle], params: Sequence[AutopilotParams] | None = None, *,
             seeds: Sequence[int | None], noise: SensorNoise | None = None,
             currents: Sequence[tuple[float, float]] | None = None, mission: Mission | None = None,
             duration_s: float | None = None, dt_s: float = DEFAULT_DT_S,
             relay_cycles_s: Sequence[float | None] | None = None, record_track: bool = False,
             kernel: str = "auto", stream=None) -> BatchResult:
    """Fly a closed-loop task (rov_hil.sim.tasks: survey, heading_hold, depth_hold) with N vehicles.

    `vehicles` is one vehicle for all or N; `params` the autopilot parameters of each (None:
    sized from each vehicle's switching budget, as `hil sim` flies it); `seeds` each
    vehicle's noise seed; `currents` each vehicle's (north, east) current [m/s]; `mission`
    the survey's (None: the task's, survey_mission()); `duration_s` the flight's (None: the
    task's); `relay_cycles_s` each vehicle's relay cycle (None: chosen by its budget, as
    `hil sim --relay-cycle` leaves it). dt_s is the model's step; the autopilot's 20 ms tick must be a whole number of
    them. kernel: "auto" (compiled where numba is installed, else plain Python, slowly),
    "compiled" insists on numba.

    This is the entry point of every batch flight of the onboard law (`hil campaign sweep`,
    `hil tune`): metrics per vehicle by hil sim's names, relay operations in `wear`.
    """
    if task not in TASKS:
        raise ValueError(f"unknown task '{task}'; choose one of: {', '.join(TASKS)}")
    if mission is not None and task != "survey":
        raise ValueError(f"a mission is flown by the survey, not by {task}")
    steps_per_tick = round(TICK_S / dt_s)
    if not 0 < dt_s <= TICK_S or abs(steps_per_tick * dt_s - TICK_S) > 1e-12:
        raise ValueError(f"dt_s must divide the autopilot's {TICK_S * 1e3:g} ms tick, got {dt_s:g} s")
    if duration_s is not None and not 0 < duration_s <= 3600:
        raise ValueError(f"duration_s must be in (0, 3600], got {duration_s:g}")
    if kernel not in ("auto", "compiled"):
        raise ValueError(f"kernel must be auto or compiled, not {kernel!r}")
    if not HAVE_NUMBA:
        if kernel == "compiled":
            raise RuntimeError(WITHOUT_NUMBA)
        print(f"hil: {WITHOUT_NUMBA}", file=stream or sys.stderr)
    t = TASKS[task] if duration_s is None else dataclasses.replace(TASKS[task], duration_s=float(duration_s))
    fleet_v = _vehicles(vehicles, len(seeds))
    n = len(fleet_v)
    if len(seeds) != n:
        raise ValueError(f"{len(seeds)} seeds for {n} vehicles")
    if currents is not None:
        if len(currents) != n:
            raise ValueError(f"{len(currents)} currents for {n} vehicles")
        fleet_v = _with_currents(fleet_v, currents)
    if params is None:
        params = [AutopilotParams.for_budget(v.relay_budget) for v in fleet_v]
    params = list(params)
    if len(params) != n:
        raise ValueError(f"{len(params)} parameter sets for {n} vehicles")
    ticks = round(t.duration_s / TICK_S) + 1
    if relay_cycles_s is not None and len(relay_cycles_s) != n:
        raise ValueError(f"{len(relay_cycles_s)} relay cycles for {n} vehicles")
    fleet = _Fleet(fleet_v, params, seeds, noise or SensorNoise(), dt_s, relay_cycles_s)
    mode = law.MODE_IDS[t.mode]
    if task == "survey" and mission is None:
        mission = survey_mission()
    wps = mission_rows(mission)
    _enter(fleet, t, mode, wps)
    due = telemetry_due(ticks)
    track = np.zeros((ticks, 5, n)) if record_track else None
    pilot = Pilot(float(t.pilot.forward), float(t.pilot.yaw), float(t.pilot.vertical))
    target = t.depth_target_m if t.depth_target_m is not None else math.radians(t.heading_target_deg or 0.0)
    done = {"metrics": np.zeros(n, batch_loop.METRICS_DTYPE), "finished": np.zeros(n, dtype=bool),
            "flown_s": np.zeros(n), "steps": 0}
    early_exit = task == "survey" and not record_track  # a recorded track is the whole flight's
    chunk = _CHUNK_TICKS if early_exit else ticks
    k = 0
    while k < ticks and len(fleet.alive):
        stop = min(ticks, k + chunk)
        f = fleet
        f.X = batch_loop.fly_ticks(
            k, stop, steps_per_tick, round(dt_s * 1e6), due, _TASK_IDS[task], mode, pilot, wps, t.band,
            t.steady_after_s, target, f.X, f.PT, f.CO, f.current, f.tether, f.k, f.dead, f.ratio, f.gains,
            f.supply, f.tc, f.decay, f.mean_gain, f.alloc, f.thrust, f.banks, f.aps, f.P, f.navs, f.rngs,
            f.sig, f.bias, f.demands, f.metrics, track)
        flown = min(stop, ticks - 1) - k
        done["steps"] += flown * steps_per_tick * len(f.alive)
        k = stop
        if early_exit and k < ticks:
            fin = (f.aps["finished"] & (f.metrics["leg"] >= len(wps) - 1)) | f.metrics["diverged"]
            if fin.any() and (fin.all() or fin.sum() >= max(1, len(fin) // 8)):
                _retire(done, f, fin, (k - 1) * TICK_S)
                f.keep(np.nonzero(~fin)[0])
    if len(fleet.alive):
        _retire(done, fleet, np.ones(len(fleet.alive), dtype=bool), (ticks - 1) * TICK_S)
    result = _result(t, done, fleet_v, steps_per_tick, round(dt_s * 1e6), ticks)
    if track is not None:
        result.track = np.moveaxis(track, 2, 0).copy()
    return result


@dataclass
class ProgrammeResult:
    """Per-vehicle figures of open-loop relay programmes (arrays of N)."""

    distance_m: np.ndarray  # horizontal path length of the 50 Hz track
    max_depth_m: np.ndarray
    final_state: np.ndarray  # (13, N)
    simulated_s: float
    vehicle_steps: int


def fly_programmes(vehicles: Sequence[Vehicle], programmes: Sequence[Programme], duration_s: float, *,
                   dt_s: float = DEFAULT_DT_S, start_depth_m: float = START[2]) -> ProgrammeResult:
    """Open-loop relay programmes, one per vehicle (e.g. differently seeded prbs): each
    vehicle's levels forced on its relay bank at every step, as Simulator.set_levels does,
    then the contacts after the switch delay, the thrust law, lag and RK4."""
    vehicles = list(vehicles)
    n = len(vehicles)
    if len(programmes) != n:
        raise ValueError(f"{len(programmes)} programmes for {n} vehicles")
    fleet = _Fleet(vehicles, None, None, SensorNoise(), dt_s)
    fleet.X[2] = start_depth_m
    steps = round(duration_s / dt_s)
    progs, which = _distinct(programmes)
    t_grid = np.arange(steps) * dt_s
    levels = np.ascontiguousarray(np.array([[p.levels_at(t) for p in progs] for t in t_grid], dtype=np.int64)
                                  .reshape(steps, len(progs), -1))
    distance = np.zeros(n)
    max_depth = fleet.X[2].copy()
    f = fleet
    X = batch_loop.fly_levels(levels, which.astype(np.int64), round(dt_s * 1e6), max(1, round(TICK_S / dt_s)), f.X,
                              f.PT, f.CO, f.current, f.tether, f.k, f.dead, f.ratio, f.gains, f.supply, f.tc, f.decay,
                              f.mean_gain, f.alloc, f.thrust, f.banks, distance, max_depth)
    return ProgrammeResult(distance, max_depth, X, steps * dt_s, steps * n)


def _with_currents(vehicles: list[Vehicle], currents) -> list[Vehicle]:
    from rov_hil.sim.manoeuvres import with_current

    cache: dict[tuple, Vehicle] = {}
    out = []
    for v, (north, east) in zip(vehicles, currents):
        key = (id(v), float(north), float(east))
        if key not in cache:
            cache[key] = with_current(v, float(north), float(east))
        out.append(cache[key])
    return out


def _enter(fleet: _Fleet, task, mode: int, wps: np.ndarray) -> None:
    """The task's start, as fly_manoeuvre makes it: a hold task's mode entered from power-on
    and its target set (rov_hil.sim.manoeuvres.hold_autopilot), a survey's mission loaded."""
    n = len(fleet.alive)
    if task.name == "survey":
        for j in range(n):
            law.set_mission_of(fleet.aps, j)
        return
    for j in range(n):
        nav = nav_tuple(_empty_nav())
        law.update_of(fleet.aps, j, fleet.P, mode, nav, Pilot(0.0, 0.0, 0.0), wps)
    if task.depth_target_m is not None:
        fleet.aps["depth_target_m"] = task.depth_target_m
    if task.heading_target_deg is not None:
        fleet.aps["heading_target_rad"] = math.radians(task.heading_target_deg)


def _empty_nav():
    from rov_hil.control.navigation import Navigator

    return Navigator().state(0.0)


def _retire(done: dict, fleet: _Fleet, which: np.ndarray, flown_s: float) -> None:
    idx = fleet.alive[which]
    done["metrics"][idx] = fleet.metrics[which]
    done["finished"][idx] = fleet.aps["finished"][which]
    done["flown_s"][idx] = flown_s


def _ops(row) -> dict[str, int]:
    return dict(zip(RELAY_NAMES, (int(v) for v in row)))


def _result(task, done: dict, vehicles: list[Vehicle], steps_per_tick: int, step_us: int, ticks: int) -> BatchResult:
    """The task's metrics per vehicle, as fly_manoeuvre computes them from one track."""
    from rov_hil.sim.manoeuvres import Metric, wear_metrics

    m = done["metrics"]
    n = len(m)
    tick_s = lambda k: (k * steps_per_tick * step_us) / 1e6  # noqa: E731 (the loop's clock)
    rows: list[list[Metric]] = []
    wear: list[WearReport] = []
    notes: list[str] = []
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(n):
            r, v = m[j], vehicles[j]
            out: list[Metric] = []
            if task.name == "survey":
                # rov_hil.control.mission.survey_errors' ending: the last lane end the track
                # passed (the last tick when none), 0 when it never reached the first waypoint
                count = int(r["xte_n"])
                leg_ended = not math.isnan(r["end_t_s"])
                end_t = float(r["end_t_s"]) if leg_ended else (tick_s(ticks - 1) if r["started"] else 0.0)
                done_t = end_t if done["finished"][j] else math.inf
                window = min(done_t, task.duration_s)
                if not math.isfinite(done_t) or not r["started"] or not leg_ended:
                    ops, changes = (r["ops_last"], r["changes_last"]) if window > 0 else (np.zeros(6), 0)
                else:
                    ops, changes = r["ops_end"], r["changes_end"]
                w = WearReport(_ops(ops), window, int(changes), v.relay_budget)
                out += [
                    Metric("cross-track RMSE", math.sqrt(r["xte_sq"] / count) if count else math.nan, "m"),
                    Metric("maximum cross-track error", float(r["xte_max"]) if count else math.nan, "m"),
                    Metric("depth RMSE", math.sqrt(r["depth_sq"] / count) if count else math.nan, "m"),
                    Metric("survey time", done_t, "s"),
                ]
            else:
                last = int(r["outside_last"])
                settle = 0.0 if last < 0 else (math.inf if last == ticks - 1 else tick_s(last + 1) - tick_s(0))
                words, unit = ("depth", "m") if task.name == "depth_hold" else ("heading", "deg")
                steady = int(r["steady_n"])
                w = WearReport(_ops(r["ops_last"]), task.duration_s, int(r["changes_last"]), v.relay_budget)
                out += [
                    Metric("settling time", settle, "s"),
                    Metric(f"steady {words} error", r["steady_abs"] / steady if steady else math.nan, unit),
                    Metric(f"{words} RMSE", math.sqrt(r["steady_sq"] / steady) if steady else math.nan, unit),
                ]
            out += wear_metrics(w)
            if task.name == "depth_hold":
                out.append(Metric("vertical relay switches", w.per_min("V_EN") + w.per_min("V_REV"), "per minute"))
            if r["diverged"]:
                out = [dataclasses.replace(x, value=math.nan) for x in out]
            rows.append(out)
            wear.append(w)
    if m["diverged"].any():
        notes.append(f"{int(m['diverged'].sum())} of {n} vehicles' state became non-finite: their figures are NaN")
    first = rows[0] if rows else []
    values = {x.name: np.array([float(row[i].value) for row in rows]) for i, x in enumerate(first)}
    return BatchResult(task.name, values, {x.name: x.unit for x in first}, wear, m["diverged"].copy(),
                       done["flown_s"], done["steps"], notes=notes)


__all__ = ["BatchResult", "ProgrammeResult", "fly_programmes", "fly_task", "telemetry_due"]
