"""Named manoeuvres, flown headless, each with its metrics in words.

Open loop: the paper's straight run, turn and dive, a turning circle, a 20/20 zigzag, a
spiral dive and a pseudo-random relay sequence. Closed loop, through the onboard autopilot
on the vehicle's own noisy sensor messages: depth hold, heading hold, a lawnmower survey.
Metrics are measured on the true track (the model's state), which is what a pool tracker
would see.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rov_hil.control.autopilot import Autopilot, AutopilotParams, PilotInput
from rov_hil.control.mission import survey_errors
from rov_hil.control.navigation import Navigator
from rov_hil.core.wear import RELAY_NAMES, WearReport, format_life_h
from rov_hil.files import StagedFile
from rov_hil.model import Simulator, Vehicle, initial_state
from rov_hil.model.programmes import programme
from rov_hil.sim.sensors import SensorNoise
from rov_hil.sim.simflight import fly
from rov_hil.sim.tasks import TASKS, Task, survey_mission
from rov_hil.telemetry import Record


@dataclass
class Metric:
    name: str
    value: float
    unit: str
    note: str = ""  # said after the value, in brackets (which relay)

    def line(self) -> str:
        if self.unit == "h":  # a projected life
            return f"{self.name}: {format_life_h(self.value)}" + (f" ({self.note})" if self.note else "")
        fmt = (
            f"{self.value:.0f}"
            if self.unit in ("per minute",)
            else f"{self.value:.3g}"
            if abs(self.value) < 100
            else f"{self.value:.1f}"
        )
        return f"{self.name}: {fmt} {self.unit}".rstrip()


@dataclass
class ManoeuvreResult:
    name: str
    description: str
    metrics: list[Metric]
    track: np.ndarray  # (n, 5): t, north, east, down, yaw (true state at 50 Hz)
    planned: np.ndarray | None = None  # (k, 2) planned north/east waypoints
    switches: int = 0  # thruster level changes over the whole flight
    notes: list[str] = field(default_factory=list)
    wear: WearReport | None = None  # relay operations over the measured stretch

    def metric(self, name: str) -> float:
        return next(m.value for m in self.metrics if m.name == name)


class OnboardController:
    """The autopilot fed by the vehicle's own messages, as the firmware runs it."""

    def __init__(
        self, autopilot: Autopilot, mode: str, pilot: PilotInput | Callable[[float], PilotInput] = PilotInput()  # noqa: B008 (frozen)
    ):
        self.autopilot = autopilot
        self.mode = mode
        self.pilot = pilot
        self.nav = Navigator()

    def __call__(self, t_s: float, records: list[Record]) -> tuple[float, float, float]:
        self.nav.observe(records, t_s)
        pilot = self.pilot(t_s) if callable(self.pilot) else self.pilot
        return self.autopilot.update(self.mode, self.nav.state(t_s), pilot)


class _Recorder:
    def __init__(self) -> None:
        self.rows: list[tuple[float, float, float, float, float]] = []
        self.sim: Simulator | None = None
        self._ops: list[tuple[float, dict[str, int], int]] = []  # (t, operations, level changes) per tick
        self._last_wear: WearReport | None = None

    def __call__(self, sim: Simulator) -> None:
        self.sim = sim
        s = sim.snapshot()
        self.rows.append((s.t_s, *s.position_ned_m, s.euler_rad[2]))
        self._ops.append((s.t_s, sim.relays.operations, sim.relays.switch_count))

    def wear(self, t0_s: float, t1_s: float) -> WearReport:
        """Relay operations between two times of the flight (the measured stretch)."""

        def at(t: float):
            return next(((o, c) for tt, o, c in self._ops if tt >= t - 1e-9), self._ops[-1][1:])

        (o0, c0), (o1, c1) = at(t0_s), at(t1_s)
        budget = self.sim.relays.budget or self.sim.vehicle.relay_budget
        self._last_wear = WearReport({r: o1[r] - o0[r] for r in RELAY_NAMES}, t1_s - t0_s, c1 - c0, budget)
        return self._last_wear

    @property
    def track(self) -> np.ndarray:
        return np.array(self.rows)


MANOEUVRES: dict[str, str] = {
    "straight": "straight run: both main thrusters forward for 20 s, then coast (open loop)",
    "turn": "turn: port thruster alone for 20 s (open loop)",
    "dive": "dive: vertical thruster down 8 s, coast, up 8 s (open loop)",
    "turning_circle": "turning circle: port full, starboard at half demand, 60 s (open loop)",
    "zigzag": "20/20 zigzag: swap the main thrusters at +/-20 deg of heading change (open loop)",
    "spiral_dive": "spiral dive: turning circle with the vertical thruster at half demand down (open loop)",
    "prbs": "pseudo-random relay sequence for identification, 120 s (open loop)",
    **{name: task.description for name, task in TASKS.items()},
}


def with_current(vehicle: Vehicle, north_m_s: float, east_m_s: float) -> Vehicle:
    """The vehicle in a constant current (an environment, added as the current effect)."""
    if north_m_s == 0 and east_m_s == 0:
        return vehicle
    return dataclasses.replace(
        vehicle, effects=vehicle.effects.with_effect("current", {"north_m_s": north_m_s, "east_m_s": east_m_s})
    )


def _params(given: AutopilotParams | None, vehicle: Vehicle) -> AutopilotParams:
    """The autopilot's parameters: as given, else sized from the vehicle's switching budget."""
    return dataclasses.replace(given) if given else AutopilotParams.for_budget(vehicle.relay_budget)


def wear_metrics(w: WearReport) -> list[Metric]:
    """Relay wear as metrics: operations per minute of all six relays and of each, the old
    level-change figure, and the shortest projected relay life at that rate."""
    out = [
        Metric("relay switches", w.per_min(), "per minute"),
        Metric("thruster level changes", w.level_changes_per_min, "per minute"),
    ]
    out += [Metric(f"relay {r}", w.per_min(r), "per minute") for r in RELAY_NAMES]
    out.append(Metric("shortest relay life", w.min_life_h, "h", f"{w.worst_relay}, at this rate"))
    return out


def _settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float:
    outside = np.nonzero(np.abs(err) > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(err) - 1:
        return float("inf")
    return float(t[outside[-1] + 1] - t[0])


def fly_manoeuvre(
    name: str,
    vehicle: Vehicle,
    *,
    out: str | Path | None = None,
    seed: int = 0,
    noise: SensorNoise | None = None,
    current_east_m_s: float = 0.0,
    current_north_m_s: float = 0.0,
    autopilot_params: AutopilotParams | None = None,
    relay_cycle_s: float | None = None,
    relay_mode: str = "synchronous",
    stop_when_done: bool = False,
) -> ManoeuvreResult:
    """Fly a named manoeuvre and measure it; ValueError lists the names when unknown.
    stop_when_done: a survey ends 2 s after its last lane (the metrics stop there anyway;
    what follows is station keeping), not at 240 s."""
    if name not in MANOEUVRES:
        raise ValueError(f"unknown manoeuvre '{name}'; choose one of: {', '.join(MANOEUVRES)}")
    v = with_current(vehicle, current_north_m_s, current_east_m_s)
    rec = _Recorder()
    common = dict(
        seed=seed, noise=noise, observer=rec, label=f"flying {name}", relay_cycle_s=relay_cycle_s, relay_mode=relay_mode
    )
    start = initial_state((0.0, 0.0, 1.0))
    metrics: list[Metric] = []
    planned = None
    notes: list[str] = []

    def open_loop(levels_at: Callable[[float], tuple[int, int, int]] | None, seconds: float, demands=None):
        ctrl = (lambda t, recs: demands(t)) if demands is not None else None
        fly(v, levels_at, seconds, out, controller=ctrl, state0=start, **common)

    if name in ("straight", "turn", "dive", "prbs"):
        prog = programme(name, seed=seed)
        seconds = 120.0 if name == "prbs" else prog.period_s
        open_loop(prog.levels_at, seconds)
        tr = rec.track
        if name == "straight":
            steady = tr[(tr[:, 0] > 15) & (tr[:, 0] < 20)]
            speed = np.hypot(np.diff(steady[:, 1]), np.diff(steady[:, 2])).sum() / (steady[-1, 0] - steady[0, 0])
            metrics += [
                Metric("steady speed", speed, "m/s"),
                Metric("run distance", float(np.hypot(tr[-1, 1], tr[-1, 2])), "m"),
            ]
        elif name == "turn":
            steady = tr[(tr[:, 0] > 10) & (tr[:, 0] < 20)]
            rate = np.diff(np.unwrap(steady[:, 4])).sum() / (steady[-1, 0] - steady[0, 0])
            diameter = np.ptp(steady[:, 1])
            metrics += [
                Metric("steady yaw rate", math.degrees(rate), "deg/s"),
                Metric("turning diameter", diameter, "m"),
            ]
        elif name == "dive":
            d = tr[:, 3]
            rate = (d[tr[:, 0] <= 8][-1] - d[tr[:, 0] >= 4][0]) / 4.0
            metrics += [Metric("descent rate", rate, "m/s"), Metric("maximum depth", float(d.max()), "m")]
        else:
            metrics.append(Metric("relay switches", rec.sim.relays.operation_count, ""))
            metrics += wear_metrics(rec.wear(0.0, seconds))[1:]
    elif name in ("turning_circle", "spiral_dive"):
        vertical = 0.5 if name == "spiral_dive" else 0.0
        open_loop(None, 60.0, demands=lambda t: (1.0, 0.5, vertical))
        tr = rec.track
        steady = tr[tr[:, 0] > 30]
        diameter = 0.5 * (np.ptp(steady[:, 1]) + np.ptp(steady[:, 2]))
        rate = np.diff(np.unwrap(steady[:, 4])).sum() / (steady[-1, 0] - steady[0, 0])
        metrics += [Metric("turning diameter", diameter, "m"), Metric("steady yaw rate", math.degrees(rate), "deg/s")]
        if vertical:
            metrics.append(
                Metric("descent rate", (steady[-1, 3] - steady[0, 3]) / (steady[-1, 0] - steady[0, 0]), "m/s")
            )
        metrics += wear_metrics(rec.wear(0.0, 60.0))
    elif name == "zigzag":
        state = {"dir": 1}

        def zig(t: float):
            sim = rec.sim
            if sim is not None:
                yaw = math.degrees(sim.snapshot().euler_rad[2])
                if state["dir"] > 0 and yaw > 20:
                    state["dir"] = -1
                elif state["dir"] < 0 and yaw < -20:
                    state["dir"] = 1
            return (1, 0, 0) if state["dir"] > 0 else (0, 1, 0)

        open_loop(zig, 60.0)
        yaw = np.degrees(np.unwrap(rec.track[:, 4]))
        overshoot = max(float(yaw.max()) - 20.0, float(-yaw.min()) - 20.0)
        metrics.append(Metric("heading overshoot", overshoot, "deg"))
        metrics += wear_metrics(rec.wear(0.0, 60.0))
    elif name in ("depth_hold", "heading_hold"):
        task = TASKS[name]
        ap = hold_autopilot(task, _params(autopilot_params, v))
        fly(v, None, task.duration_s, out, controller=OnboardController(ap, task.mode, task.pilot), mode=task.mode,
            state0=start, **common)
        tr = rec.track
        if name == "depth_hold":
            err = tr[:, 3] - task.depth_target_m
            words, unit = "depth", "m"
        else:
            err = np.degrees(wrap_array(tr[:, 4] - math.radians(task.heading_target_deg)))
            words, unit = "heading", "deg"
        steady = tr[:, 0] > task.steady_after_s
        w = rec.wear(0.0, task.duration_s)
        metrics += [
            Metric("settling time", _settling_time(tr[:, 0], err, task.band), "s"),
            Metric(f"steady {words} error", float(np.mean(np.abs(err[steady]))), unit),
            Metric(f"{words} RMSE", float(np.sqrt(np.mean(err[steady] ** 2))), unit),
            *wear_metrics(w),
        ]
        if name == "depth_hold":
            metrics.append(Metric("vertical relay switches", w.per_min("V_EN") + w.per_min("V_REV"), "per minute"))
    else:  # survey
        task = TASKS[name]
        mission = survey_mission()
        planned = np.array([(w.north_m, w.east_m) for w in mission.waypoints])
        ap = Autopilot(_params(autopilot_params, v))
        ap.set_mission(mission)
        ctrl = OnboardController(ap, task.mode)
        finished_at: list[float] = []

        def done(t: float) -> bool:
            if ap.guidance.finished and not finished_at:
                finished_at.append(t)
            return stop_when_done and bool(finished_at) and t >= finished_at[0] + 2.0

        fly(v, None, task.duration_s, out, controller=ctrl, mode=task.mode, state0=start, stop=done, **common)
        tr = rec.track
        xte, depth_err, legs_t = survey_errors(tr, mission)
        done_t = float(legs_t[-1]) if ap.guidance.finished else float("inf")
        if not ap.guidance.finished:
            notes.append(f"the survey did not finish within {task.duration_s:.0f} s")
        metrics += [
            Metric("cross-track RMSE", float(np.sqrt(np.mean(xte**2))) if len(xte) else float("nan"), "m"),
            Metric("maximum cross-track error", float(np.max(np.abs(xte))) if len(xte) else float("nan"), "m"),
            Metric("depth RMSE", float(np.sqrt(np.mean(depth_err**2))) if len(depth_err) else float("nan"), "m"),
            Metric("survey time", done_t, "s"),
            # Counted until the last lane ends: the station keeping after it is not the survey.
            *wear_metrics(rec.wear(0.0, min(done_t, task.duration_s))),
        ]
    return ManoeuvreResult(
        name, MANOEUVRES[name], metrics, rec.track, planned, rec.sim.relays.switch_count, notes, rec._last_wear
    )


def hold_autopilot(task: Task, params: AutopilotParams) -> Autopilot:
    """The autopilot of a hold task, in its mode with its target: the mode is entered from
    power-on (no sensor heard yet) and the target set, as a pilot does on the console."""
    ap = Autopilot(params)
    nav = Navigator().state(0.0)
    ap.update(task.mode, nav, PilotInput())
    if task.depth_target_m is not None:
        ap.depth_target_m = task.depth_target_m
    if task.heading_target_deg is not None:
        ap.heading_target_rad = math.radians(task.heading_target_deg)
    return ap


def wrap_array(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def plot_survey(result: ManoeuvreResult, path: str | Path) -> None:
    """PNG of a survey: planned lanes against the flown track."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    if result.planned is not None:
        ax.plot(result.planned[:, 1], result.planned[:, 0], "o--", color="0.4", label="planned")
    ax.plot(result.track[:, 2], result.track[:, 1], "-", color="tab:blue", lw=1.2, label="flown")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal")
    rmse = next((m.value for m in result.metrics if m.name == "cross-track RMSE"), float("nan"))
    ax.set_title(f"Lawnmower survey, cross-track RMSE {rmse:.3f} m")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    with StagedFile(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


__all__ = [
    "MANOEUVRES",
    "ManoeuvreResult",
    "Metric",
    "OnboardController",
    "fly_manoeuvre",
    "plot_survey",
    "with_current",
]
