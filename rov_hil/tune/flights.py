"""The flights a candidate is judged on, and the evaluator that hands them to the engine.

Each task is a named manoeuvre of `hil sim` (rov_hil.sim.manoeuvres), flown through the
onboard autopilot on the vehicle's own noisy sensors, measured on the true track: the
tracking figure the issue's bars use, and the relay operations over the measured stretch.

The evaluator is the one seam between the search and the simulator. `BatchEvaluator` (the
default) hands the engine one task per draw carrying every candidate of a generation, flown
as one batch of vehicles on the compiled onboard law (rov_hil.sim.batch.fly_task: each
vehicle its own parameter vector, relay cycle, current and seed); `ScalarEvaluator` flies one
vehicle per engine task through the scalar Simulator (about 1 s of CPU per flight). Both
fly the same law on the same numbers and return the same records (tests/test_tune_search.py).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from rov_hil.campaign.engine import Task
from rov_hil.model import Vehicle
from rov_hil.tune.draws import Draw
from rov_hil.tune.space import flight_settings


@dataclass(frozen=True)
class TaskSpec:
    manoeuvre: str
    metric: str  # the tracking figure (a metric of the manoeuvre)
    unit: str
    words: str
    # All relays' operations a minute the task may cost (inf: the budget alone bounds it).
    ops_max_per_min: float = math.inf


# The caps are the wear a pilot accepts for each task on a vehicle of this class: a survey's
# lane turns and crab corrections earn more switching than holding a heading at rest. At
# AMC ROV-IV's budget (167 a minute per relay, 10 h of 100,000 operations) they keep the two
# main ENABLE relays, which do most of the switching, near or under their budget together.
# The depth hold's is a sixth of its relay's budget: the untuned law spends 7-11 a minute,
# and a tune that bought a millimetre with 140 (seen) made every survey pay for it.
TASKS: dict[str, TaskSpec] = {
    "survey": TaskSpec("survey", "cross-track RMSE", "m", "lawnmower survey (AUTO), cross-track RMSE", 300.0),
    "heading_hold": TaskSpec("heading_hold", "heading RMSE", "deg",
                             "heading hold (STABILIZE at half demand), heading RMSE after 20 s", 180.0),
    # The depth PID holds depth in every task: what it switches, AUTO's survey pays too.
    "depth_hold": TaskSpec("depth_hold", "depth RMSE", "m", "depth hold (ALT_HOLD) 1 m to 2 m, depth RMSE after 30 s",
                           30.0),
}


@dataclass(frozen=True)
class FlightResult:
    """One flight's figures: tracking in the task's unit, relay operations per minute (all six
    relays), the budget's use (the busiest relay's rate over its allowed rate: above 1 the
    relays wear out before the vehicle file's target life), and whether the task ended."""

    tracking: float
    ops_per_min: float
    budget_use: float
    busiest_relay: str
    finished: bool
    cpu_s: float = 0.0

    def as_json(self) -> dict:
        return asdict(self)


def fly_task(task: str, vehicle: Vehicle, values: Mapping[str, float], draw: Draw) -> FlightResult:
    """Fly one task with the parameter values in one draw's conditions."""
    import time

    from rov_hil.sim.manoeuvres import fly_manoeuvre

    cpu0 = time.process_time()
    spec = TASKS[task]
    params, cycle = flight_settings(values, vehicle)
    r = fly_manoeuvre(spec.manoeuvre, draw.vehicle(vehicle), seed=draw.seed, current_north_m_s=draw.current_north_m_s,
                      current_east_m_s=draw.current_east_m_s, autopilot_params=params, relay_cycle_s=cycle,
                      stop_when_done=True)
    finished = not r.notes  # a survey that did not end within 240 s says so
    return _result(r.wear, r.metric(spec.metric), finished, time.process_time() - cpu0)


def _result(wear, tracking: float, finished: bool, cpu_s: float) -> FlightResult:
    """A FlightResult from a flight's relay operations (WearReport) and tracking figure."""
    import math

    budget = wear.budget
    use = max(wear.per_min(n) / budget.allowed_per_min(n) for n in wear.ops)
    busiest = max(wear.ops, key=lambda n: wear.per_min(n) / budget.allowed_per_min(n))
    return FlightResult(tracking if math.isfinite(tracking) else math.inf, wear.per_min(), use, busiest, finished,
                        cpu_s)


def fly_batch(task: str, vehicle: Vehicle, candidates: Sequence[Mapping[str, float]], draw: Draw) -> list[FlightResult]:
    """Fly one task with every candidate's parameter values at once, in one draw's conditions:
    a batch of vehicles on the compiled onboard law, each with its own parameters and relay
    cycle, all with the draw's model, current and seed."""
    import time

    from rov_hil.sim.batch import fly_task as fly_batch_task

    cpu0 = time.process_time()
    spec = TASKS[task]
    settings = [flight_settings(values, vehicle) for values in candidates]
    n = len(settings)
    r = fly_batch_task(spec.manoeuvre, draw.vehicle(vehicle), [p for p, _ in settings], seeds=[draw.seed] * n,
                       currents=[(draw.current_north_m_s, draw.current_east_m_s)] * n,
                       relay_cycles_s=[c for _, c in settings])
    tracking = r.metric(spec.metric)
    # as the scalar flight says: a survey that did not end within its time is not finished
    finished = np.isfinite(r.metric("survey time")) if task == "survey" else np.ones(n, dtype=bool)
    cpu_s = (time.process_time() - cpu0) / max(n, 1)
    return [_result(r.wear[j], float(tracking[j]), bool(finished[j]), cpu_s) for j in range(n)]


def _fly_batch_job(task: str, vehicle: Vehicle, candidates: list[dict[str, float]], draw: Draw) -> list[dict]:
    """The batch evaluator's unit of work: every candidate in one draw."""
    return [f.as_json() for f in fly_batch(task, vehicle, candidates, draw)]


class BatchEvaluator:
    """One engine task per draw: every candidate of the generation as one batch of vehicles."""

    name = "batch of vehicles on the compiled law, one task per draw"

    def jobs(self, task: str, vehicle: Vehicle,
             pairs: Sequence[tuple[str, str, dict[str, float], Draw]]) -> tuple[object, list[Task]]:
        """The engine's function and tasks for (candidate key, draw tag, values, draw) pairs."""
        by_draw: dict[str, tuple[Draw, list[tuple[str, dict[str, float]]]]] = {}
        for key, tag, values, draw in pairs:
            by_draw.setdefault(tag, (draw, []))[1].append((key, values))
        tasks = []
        for tag, (draw, cands) in by_draw.items():
            keys = "|".join(k for k, _ in cands)
            tasks.append(Task(f"{tag}||{keys}", (task, vehicle, [v for _, v in cands], draw),
                              f"{task} {len(cands)} candidates {tag}"))
        return _fly_batch_job, tasks

    @staticmethod
    def results(outcome) -> list[tuple[str, str, FlightResult]]:
        """(candidate key, draw tag, result) for every candidate of one engine outcome."""
        tag, _, keys = outcome.task.id.partition("||")
        return [(key, tag, FlightResult(**d)) for key, d in zip(keys.split("|"), outcome.value)]


def _fly_job(task: str, vehicle: Vehicle, values: dict[str, float], draw: Draw) -> dict:
    """The engine's unit of work (a top-level function: Dask pickles it by name)."""
    return fly_task(task, vehicle, values, draw).as_json()


class ScalarEvaluator:
    """One flight per engine task, on the scalar Simulator."""

    name = "scalar Simulator, one flight per task"

    def jobs(self, task: str, vehicle: Vehicle,
             pairs: Sequence[tuple[str, str, dict[str, float], Draw]]) -> tuple[object, list[Task]]:
        """The engine's function and tasks for (candidate key, draw tag, values, draw) pairs."""
        return _fly_job, [Task(f"{key}|{tag}", (task, vehicle, values, draw), f"{task} {key} {tag}")
                          for key, tag, values, draw in pairs]

    @staticmethod
    def results(outcome) -> list[tuple[str, str, FlightResult]]:
        """(candidate key, draw tag, result) from one engine outcome."""
        key, _, tag = outcome.task.id.rpartition("|")
        return [(key, tag, FlightResult(**outcome.value))]
