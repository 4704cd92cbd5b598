"""The objective: tracking error over the draws, with the relay budget as a constraint.

A candidate's score is the mean of its tracking figure over the draws (every candidate flies
the same draws); it is feasible when, in every draw, the busiest relay stays within a share
of the rate that lets it last the vehicle file's target life ([relays.budget]) and the task
ends (a survey that does not finish within 240 s tracks nothing). The share is the one the
relay bank sizes its own modulation for (rov_hil.model.relays.MODULATION_SHARE, 0.6): a task
flown alone may not spend the margin the budget keeps for turns, mode changes and the pilot. The optimiser ranks by the
feasibility rule (Deb, 2000): feasible candidates by their tracking, all of them before
any infeasible one, infeasible ones by how far they break the constraint. CMA-ES only
uses the ranking, so one number carries the rule.

The chosen point is the feasible candidate with the fewest relay operations among those
whose tracking is within `tolerance` of the best: on the trade-off curve, where a little
tracking buys a lot of wear, the wear is kept.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

from rov_hil.model.relays import MODULATION_SHARE
from rov_hil.tune.flights import FlightResult

INFEASIBLE = 1e6  # above every tracking figure in every unit


@dataclass(frozen=True)
class Score:
    budget_share: float  # the share of the budget a feasible candidate may use
    tracking_mean: float
    tracking_worst: float
    ops_mean: float
    ops_worst: float
    budget_use_worst: float
    unfinished: int
    flights: int

    @property
    def feasible(self) -> bool:
        return self.budget_use_worst <= self.budget_share and self.unfinished == 0

    @property
    def violation(self) -> float:
        return max(0.0, self.budget_use_worst - self.budget_share) + self.unfinished

    @property
    def fitness(self) -> float:
        """One number that orders candidates by the feasibility rule (lower is better)."""
        if self.feasible:
            return self.tracking_mean
        return INFEASIBLE * (1.0 + self.violation)

    def as_json(self) -> dict:
        return {**asdict(self), "feasible": self.feasible}


def score(results: Sequence[FlightResult], budget_share: float = MODULATION_SHARE) -> Score:
    track = [r.tracking for r in results]
    ops = [r.ops_per_min for r in results]
    mean = sum(track) / len(track) if all(math.isfinite(t) for t in track) else math.inf
    return Score(budget_share, mean, max(track), sum(ops) / len(ops), max(ops), max(r.budget_use for r in results),
                 sum(not r.finished for r in results), len(results))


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
