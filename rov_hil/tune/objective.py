"""The objective: tracking error over the draws, with the relay budget as a constraint.

A candidate's score is the mean of its tracking figure over the draws (every candidate flies
the same draws); it is feasible when, in every draw, the task ends (a survey that does not
finish within 240 s tracks nothing) and the relays keep two limits:

- the busiest relay within a share (default 1: all of it) of the rate that lets it last the
  vehicle file's target life ([relays.budget]): the wear the vehicle file allows;
- all the relays together within the task's operations a minute (rov_hil.tune.flights'
  TASKS, or --ops-max): the wear a pilot sees as "relay switches". The busiest relay alone
  does not bound it: a law that spreads its switching over both main relays can keep each
  within its budget while switching twice as often in all.

The optimiser ranks by the feasibility rule (Deb, 2000): feasible candidates by their
tracking, all of them before any infeasible one, infeasible ones by how far they break the
constraints. CMA-ES only uses the ranking, so one number carries the rule.

The chosen point is the feasible candidate with the fewest relay operations among those
whose tracking is within `tolerance` of the best: on the trade-off curve, where a little
tracking buys a lot of wear, the wear is kept.

The chosen point is then flown, beside the start, on draws the search never saw. Unless they
confirm it (`confirmed`), the task keeps its start: a search ranks candidates on a few draws,
and one that wins there by a hair can lose on others (the reference vehicle's depth hold,
tuned on 8 draws: 0.0185 -> 0.0149 m on fresh ones, its worst 0.0192 -> 0.0196, and 7 % worse
than the defaults in `hil sim`'s cross current). A tune must not leave a vehicle flying worse.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

from rov_hil.tune.flights import FlightResult

INFEASIBLE = 1e6  # above every tracking figure in every unit


@dataclass(frozen=True)
class Score:
    budget_share: float  # the share of the budget a feasible candidate may use
    ops_max_per_min: float  # all relays' operations a minute a feasible candidate may make (inf: no cap)
    tracking_mean: float
    tracking_worst: float
    ops_mean: float
    ops_worst: float
    budget_use_worst: float
    unfinished: int
    flights: int

    @property
    def feasible(self) -> bool:
        return (self.budget_use_worst <= self.budget_share and self.ops_worst <= self.ops_max_per_min
                and self.unfinished == 0)

    @property
    def violation(self) -> float:
        over_ops = max(0.0, self.ops_worst / self.ops_max_per_min - 1.0) if math.isfinite(self.ops_max_per_min) else 0.0
        return max(0.0, self.budget_use_worst - self.budget_share) + over_ops + self.unfinished

    @property
    def fitness(self) -> float:
        """One number that orders candidates by the feasibility rule (lower is better)."""
        if self.feasible:
            return self.tracking_mean
        return INFEASIBLE * (1.0 + self.violation)

    def as_json(self) -> dict:
        d = {**asdict(self), "feasible": self.feasible}
        if not math.isfinite(self.ops_max_per_min):
            d["ops_max_per_min"] = None  # JSON has no infinity
        return d


def score(results: Sequence[FlightResult], budget_share: float = 1.0, ops_max_per_min: float = math.inf) -> Score:
    track = [r.tracking for r in results]
    ops = [r.ops_per_min for r in results]
    mean = sum(track) / len(track) if all(math.isfinite(t) for t in track) else math.inf
    return Score(budget_share, ops_max_per_min, mean, max(track), sum(ops) / len(ops), max(ops),
                 max(r.budget_use for r in results), sum(not r.finished for r in results), len(results))


def confirmed(before: Score, after: Score) -> bool:
    """Whether the check draws confirm a tune over its start: where the start kept the
    constraints, the tune keeps them too and tracks no worse, in the mean and in the worst
    draw; where it broke them, the tune breaks them less, or not at all."""
    if not before.feasible:
        return after.feasible or after.violation < before.violation
    no_worse = after.tracking_mean <= before.tracking_mean and after.tracking_worst <= before.tracking_worst
    return after.feasible and no_worse


def choose(scored: Sequence[tuple[str, Score]], tolerance: float) -> str:
    """The key of the chosen candidate (see the module's docstring). With none feasible, the
    one that breaks the constraint least among those that track no worse than the start
    (the first): a tune that cannot meet the budget moves towards it without flying worse."""
    feasible = [(k, s) for k, s in scored if s.feasible]
    if not feasible:
        start = scored[0][1].tracking_mean
        return min(((k, s) for k, s in scored if s.tracking_mean <= start), key=lambda ks: ks[1].violation)[0]
    best = min(s.tracking_mean for _, s in feasible)
    near = [(k, s) for k, s in feasible if s.tracking_mean <= best * (1.0 + tolerance)]
    return min(near, key=lambda ks: (ks[1].ops_mean, ks[1].tracking_mean))[0]


def pareto(scored: Sequence[tuple[str, Score]]) -> list[str]:
    """Keys of the feasible candidates no other feasible one beats on both tracking and wear,
    in order of wear."""
    pts = sorted(((s.ops_mean, s.tracking_mean, k) for k, s in scored if s.feasible))
    front, best = [], math.inf
    for _ops, track, key in pts:
        if track < best:
            front.append(key)
            best = track
    return front
