"""The search: CMA-ES over each task's parameters, the flights on the campaign engine.

Why CMA-ES (the `cma` package, N. Hansen's reference implementation): the objective is a
simulation through relays, so it is noisy, flat in places and stepped (a relay switches or
it does not); it has no gradient, and one evaluation is a batch of flights. CMA-ES needs
only the ranking of a generation, so the feasibility rule and the noise of the draws cost
it nothing; a generation is a population evaluated at once, which is what the engine runs
in parallel; with a seed it asks for the same candidates again, which makes a stopped tune
resumable from its journal without storing the optimiser's state. Bounds are handled by
the package (every parameter is searched in [0, 1]). Optuna's TPE suits categorical and
conditional spaces, which this one is not; scipy's differential evolution needs more
evaluations for the same progress on a handful of dimensions and has no ask/tell.

The tasks are tuned one after another, each on its own parameters (rov_hil.tune.space), the
later ones flying with the earlier ones' result. Every candidate flies the same search
draws; the start (the vehicle's defaults, or --start) is a candidate too, so the chosen
point is never worse than the start on those draws. Other starting points join the start
(rov_hil.tune.space.model_guesses: each switch the other way, the heading hold's trim the
model asks for), and the search begins from the best of them. Then each parameter's sensitivity
(one at a time, up and down) and a check, before and after, on draws the search never saw.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from rov_hil.errors import UserError
from rov_hil.model import Vehicle
from rov_hil.progress import Progress
from rov_hil.tune.draws import Draw, Uncertain, robust_draws
from rov_hil.tune.flights import TASKS, BatchEvaluator, FlightResult
from rov_hil.tune.journal import Journal
from rov_hil.tune.objective import Score, choose, confirmed, score
from rov_hil.tune.paramfile import format_value
from rov_hil.tune.space import TASK_DIMENSIONS, Dimension, model_guesses, round_value

SENSITIVITY_DRAWS = 2  # the first search draws: enough to tell a parameter that matters


@dataclass(frozen=True)
class TuneSettings:
    """What decides the flights (and so what a journal must match to be resumed)."""

    tasks: tuple[str, ...]
    draws: int = 8
    check_draws: int = 5
    current_max_m_s: float = 0.15
    generations: int = 20
    population: int | None = None  # None: CMA-ES's default for the dimension (8-9 here)
    seed: int = 0
    sigma0: float = 0.2  # the first step, as a share of each parameter's range
    tolerance: float = 0.05  # tracking within this share of the best: the fewest relay operations wins
    budget_share: float = 1.0  # of the busiest relay's allowed rate (rov_hil.tune.objective)
    ops_max_per_min: float | None = None  # all relays, every task (None: each task's own, flights.TASKS)

    def ops_cap(self, task: str) -> float:
        """All relays' operations a minute a candidate of `task` may make."""
        return self.ops_max_per_min if self.ops_max_per_min is not None else TASKS[task].ops_max_per_min

    def journal_settings(self, vehicle: Vehicle, start: Mapping[str, float], uncertain: Sequence[Uncertain]) -> dict:
        return {"tasks": list(self.tasks), "draws": self.draws, "check_draws": self.check_draws,
                "current_max_m_s": self.current_max_m_s, "generations": self.generations,
                "population": self.population, "seed": self.seed, "sigma0": self.sigma0,
                "vehicle": hashlib.sha1(repr(vehicle).encode()).hexdigest()[:16],
                "start": {k: format_value(v) for k, v in sorted(start.items())},
                "uncertain": [[u.effect, u.parameter, u.lo, u.hi] for u in uncertain]}


@dataclass
class Candidate:
    key: str
    values: dict[str, float]
    generation: int  # 0: the start
    score: Score | None = None


@dataclass
class TaskOutcome:
    task: str
    dimensions: tuple[Dimension, ...]
    start: dict[str, float]  # this task's parameters before
    chosen: Candidate | None = None
    candidates: list[Candidate] = field(default_factory=list)
    best_by_generation: list[float] = field(default_factory=list)
    sensitivity: list[dict] = field(default_factory=list)
    before: Score | None = None  # on the check draws
    after: Score | None = None
    kept_start: bool = False  # the check draws did not confirm the chosen point: the start is kept
    tuned: Score | None = None  # the chosen point's check when it was not kept
    before_flights: list[FlightResult] = field(default_factory=list)
    after_flights: list[FlightResult] = field(default_factory=list)


@dataclass
class TuneResult:
    settings: TuneSettings
    start: dict[str, float]
    final: dict[str, float]
    tasks: list[TaskOutcome]
    search_draws: list[Draw]
    check_draws: list[Draw]
    flights_flown: int = 0
    flights_reused: int = 0
    cpu_s: float = 0.0
    wall_s: float = 0.0
    evaluator: str = ""
    workers: int = 0


def values_key(task: str, values: Mapping[str, float]) -> str:
    text = task + ";" + ",".join(f"{k}={format_value(v)}" for k, v in sorted(values.items()))
    return task + "-" + hashlib.sha1(text.encode()).hexdigest()[:16]


class _Runner:
    """Flies (task, values) in draws through the engine, the journal in front of it."""

    def __init__(self, engine, journal: Journal, vehicle: Vehicle, evaluator, bar: Progress,
                 label: Callable[[], str]) -> None:
        self.engine, self.journal, self.vehicle, self.evaluator = engine, journal, vehicle, evaluator
        self.bar, self.label = bar, label
        self.done = 0
        self.flown = 0
        self.cpu_s = 0.0

    def fly(self, task: str, candidates: Sequence[tuple[str, dict[str, float]]],
            draws: Sequence[tuple[str, Draw]]) -> dict[tuple[str, str], FlightResult]:
        """{(candidate key, draw tag): result} for every candidate in every draw."""
        out: dict[tuple[str, str], FlightResult] = {}
        todo: dict[tuple[str, str], tuple[dict[str, float], Draw]] = {}
        for key, values in candidates:
            for tag, draw in draws:
                hit = self.journal.get(f"{key}|{tag}")
                if hit is not None:
                    out[(key, tag)] = hit
                    self._tick()
                else:
                    todo[(key, tag)] = (values, draw)
        if todo:
            fn, jobs = self.evaluator.jobs(task, self.vehicle, [(k, t, v, d) for (k, t), (v, d) in todo.items()])

            def done(outcome) -> None:
                if not outcome.ok:  # a simulator bug, not a bad candidate: say so, keep the journal
                    raise UserError(f"a {task} flight failed ({outcome.task.label}): {outcome.error}")
                for key, tag, result in self.evaluator.results(outcome):
                    out[(key, tag)] = result
                    self.journal.put(f"{key}|{tag}", result)
                    self.flown += 1
                    self.cpu_s += result.cpu_s
                    self._tick()

            self.engine.run(fn, jobs, done, label="hil tune", key_prefix=f"tune-{task}", progress=False)
        return out

    def _tick(self) -> None:
        self.done += 1
        self.bar.label = self.label()
        self.bar.update(self.done)


def _population(settings: TuneSettings, n: int) -> int:
    return settings.population or 4 + int(3 * math.log(n))


def total_flights(settings: TuneSettings, guesses: int = 0) -> int:
    """Flights a tune asks for (some may come from a journal), with `guesses` candidates the
    model adds to the first generations."""
    total = guesses * settings.draws
    for task in settings.tasks:
        n = len(TASK_DIMENSIONS[task])
        total += (1 + settings.generations * _population(settings, n)) * settings.draws
        total += (2 * n + 1) * min(SENSITIVITY_DRAWS, settings.draws)  # and the chosen point again
        total += 2 * settings.check_draws
    return total


def tune(vehicle: Vehicle, settings: TuneSettings, *, start: Mapping[str, float], engine, journal: Journal,
         uncertain: Sequence[Uncertain] = (), evaluator=None, stream=None) -> TuneResult:
    """Search, choose, measure each parameter's sensitivity, check before and after."""
    import cma

    evaluator = evaluator or BatchEvaluator()
    t0 = time.monotonic()
    search = robust_draws(settings.draws, current_max_m_s=settings.current_max_m_s, uncertain=list(uncertain),
                          seed=settings.seed, first_noise_seed=1000 * (settings.seed + 1))
    check = robust_draws(settings.check_draws, current_max_m_s=settings.current_max_m_s, uncertain=list(uncertain),
                         seed=settings.seed + 7919, first_noise_seed=1000 * (settings.seed + 1) + 500)
    s_tags = [(f"s{k}", d) for k, d in enumerate(search)]
    c_tags = [(f"c{k}", d) for k, d in enumerate(check)]
    values = dict(start)
    outcomes: list[TaskOutcome] = []
    status = {"text": "starting"}
    guesses = sum(len(model_guesses(task, vehicle, values)) for task in settings.tasks)
    bar = Progress("hil tune", total_flights(settings, guesses), stream=stream)
    runner = _Runner(engine, journal, vehicle, evaluator, bar, lambda: f"hil tune: {status['text']}")
    with bar:
        for index, task in enumerate(settings.tasks):
            dims = TASK_DIMENSIONS[task]
            out = TaskOutcome(task, dims, {d.name: values[d.name] for d in dims})
            outcomes.append(out)
            unit = TASKS[task].unit

            def flown(cands: list[Candidate], task=task, out=out, unit=unit) -> None:
                best = out.best_by_generation[-1] if out.best_by_generation else math.inf
                status["text"] = (f"{task} generation {cands[0].generation}/{settings.generations}, best so far "
                                  + (f"{best:.3g} {unit}" if math.isfinite(best) else "-"))
                res = runner.fly(task, [(c.key, c.values) for c in cands], s_tags)
                for c in cands:
                    c.score = score([res[(c.key, tag)] for tag, _ in s_tags], settings.budget_share,
                                    settings.ops_cap(task))
                out.candidates += cands
                feasible = [c.score.tracking_mean for c in out.candidates if c.score.feasible]
                out.best_by_generation.append(min(feasible) if feasible else math.inf)

            first = dict(values)
            zero = [Candidate(values_key(task, first), first, 0)]
            zero += [Candidate(values_key(task, g), g, 0) for g in model_guesses(task, vehicle, first)]
            flown(zero)
            # CMA-ES starts from the best of the start and the model's guesses.
            origin = min(zero, key=lambda c: c.score.fitness).values
            es = cma.CMAEvolutionStrategy([d.position(origin[d.name]) for d in dims], settings.sigma0,
                                          {"bounds": [0.0, 1.0], "seed": settings.seed * 100 + index + 1,
                                           "popsize": _population(settings, len(dims)), "verbose": -9})
            for g in range(1, settings.generations + 1):
                xs = es.ask()
                cands = []
                for x in xs:
                    v = dict(values)
                    v.update({d.name: d.value(xi) for d, xi in zip(dims, x)})
                    cands.append(Candidate(values_key(task, v), v, g))
                flown(cands)
                es.tell(xs, [c.score.fitness for c in cands])
            key = choose([(c.key, c.score) for c in out.candidates], settings.tolerance)
            out.chosen = next(c for c in out.candidates if c.key == key)
            # The check, before the next task is tuned on top: the start and the chosen point
            # on draws the search never flew.
            status["text"] = f"{task}: the check on fresh draws"
            share, cap = settings.budget_share, settings.ops_cap(task)
            tuned = out.chosen.values
            res = runner.fly(task, [(zero[0].key, first), (out.chosen.key, tuned)], c_tags)
            out.before_flights = [res[(zero[0].key, t)] for t, _ in c_tags]
            out.after_flights = [res[(out.chosen.key, t)] for t, _ in c_tags]
            out.before = score(out.before_flights, share, cap)
            out.after = score(out.after_flights, share, cap)
            if not confirmed(out.before, out.after):
                out.kept_start, out.tuned = True, out.after
                out.chosen, out.after, out.after_flights = zero[0], out.before, out.before_flights
            values = dict(out.chosen.values)
        status["text"] = "sensitivities"
        bar.label = runner.label()
        for out in outcomes:
            _sensitivity(out, runner, s_tags[:SENSITIVITY_DRAWS], settings.budget_share, settings.ops_cap(out.task))
    return TuneResult(settings, dict(start), values, outcomes, search, check, runner.flown, journal.reused,
                      runner.cpu_s, time.monotonic() - t0, evaluator.name, getattr(engine, "n_workers", 0))


def _sensitivity(out: TaskOutcome, runner: _Runner, tags: Sequence[tuple[str, Draw]], share: float,
                 cap: float) -> None:
    """Each parameter one step up and one down from the chosen point (a tenth more and less,
    or a tenth of the range for a linear parameter at zero; a switch the other way), on the
    first search draws."""
    centre = out.chosen.values
    cands = []
    for d in out.dimensions:
        v = centre[d.name]
        if d.switch:  # the other way, and (a repeat of the centre) this way
            steps = (d.other_way(v), v)
        elif d.log or v > 0:
            steps = (round_value(v * 1.1), round_value(v / 1.1))
        else:
            steps = (round_value(v + 0.1 * (d.hi - d.lo)), v)
        for s in steps:
            trial = dict(centre)
            trial[d.name] = s
            cands.append((d.name, s, values_key(out.task, trial), trial))
    res = runner.fly(out.task, [(k, t) for _, _, k, t in cands] + [(out.chosen.key, centre)], tags)
    base = score([res[(out.chosen.key, t)] for t, _ in tags], share, cap)
    for i in range(0, len(cands), 2):
        (name, up, k_up, _), (_, down, k_down, _) = cands[i], cands[i + 1]
        s_up = score([res[(k_up, t)] for t, _ in tags], share, cap)
        s_down = score([res[(k_down, t)] for t, _ in tags], share, cap)
        out.sensitivity.append({
            "parameter": name, "value": centre[name], "up": up, "down": down,
            "tracking": base.tracking_mean, "tracking_up": s_up.tracking_mean, "tracking_down": s_down.tracking_mean,
            "ops": base.ops_mean, "ops_up": s_up.ops_mean, "ops_down": s_down.ops_mean,
        })
