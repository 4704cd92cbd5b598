"""hil tune's batch evaluator: every candidate of a generation flown as one batch of vehicles
on the compiled law gives the records the scalar Simulator gives, one flight at a time."""

from __future__ import annotations

import pytest

from rov_hil.campaign.engine import Outcome
from rov_hil.model import load_vehicle
from rov_hil.tune.draws import Draw
from rov_hil.tune.flights import BatchEvaluator, ScalarEvaluator, fly_batch, fly_task
from rov_hil.tune.space import RELAY_CYCLE

CANDIDATES = [{}, {"HDG_KP": 2.5, "STEER_GAP_S": 1.0}, {RELAY_CYCLE: 3.0, "STEER_BAND_RAD": 0.08}]


@pytest.mark.parametrize("task", ["heading_hold", "survey"])
def test_a_batch_of_candidates_gives_each_the_scalar_flights_record(task):
    vehicle = load_vehicle()
    draw = Draw(seed=7, current_north_m_s=0.05, current_east_m_s=-0.08)
    batch = fly_batch(task, vehicle, CANDIDATES, draw)
    for values, got in zip(CANDIDATES, batch):
        alone = fly_task(task, vehicle, values, draw)
        assert got.tracking == pytest.approx(alone.tracking, rel=1e-12)
        assert got.ops_per_min == pytest.approx(alone.ops_per_min, rel=1e-12)
        assert got.budget_use == pytest.approx(alone.budget_use, rel=1e-12)
        assert (got.busiest_relay, got.finished) == (alone.busiest_relay, alone.finished)
    assert len({f.tracking for f in batch}) == len(CANDIDATES)  # the candidates fly differently


def test_the_batch_evaluator_makes_one_task_per_draw_and_returns_every_candidates_scalar_record():
    vehicle = load_vehicle()
    draws = [("d0", Draw(seed=1)), ("d1", Draw(seed=2, current_east_m_s=0.1))]
    pairs = [(f"k{i}", tag, values, draw) for tag, draw in draws for i, values in enumerate(CANDIDATES[:2])]
    fn, tasks = BatchEvaluator().jobs("heading_hold", vehicle, pairs)
    assert len(tasks) == len(draws)
    got = {(k, tag): r for t in tasks for k, tag, r in BatchEvaluator.results(Outcome(t, True, fn(*t.args)))}
    scalar_fn, scalar_tasks = ScalarEvaluator().jobs("heading_hold", vehicle, pairs)
    assert len(scalar_tasks) == len(pairs)
    for t in scalar_tasks:
        (k, tag, alone), = ScalarEvaluator.results(Outcome(t, True, scalar_fn(*t.args)))
        assert got[(k, tag)].tracking == pytest.approx(alone.tracking, rel=1e-12)
        assert got[(k, tag)].ops_per_min == pytest.approx(alone.ops_per_min, rel=1e-12)
