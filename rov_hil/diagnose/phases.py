"""The diagnosis's phases, each a function over one `Run` (the flight, the nominal replays and
what the earlier phases found): localise the gap, search the library, add further effects,
swap a wrong first name out, search the catalogue of terms. workflow.diagnose runs them in
turn and phase_report (workflow.py) turns the Run into the Diagnosis a report is written from.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np

from rov_hil.diagnose.candidates import Candidate, library
from rov_hil.diagnose.changes import CHANGEABLE, changed, detect_change
from rov_hil.diagnose.data import FlightData, subtract_spans
from rov_hil.diagnose.fit import CandidateFit, Context, Replay, replay_nominal
from rov_hil.diagnose.gap import Gap, gap_of
from rov_hil.diagnose.localise import Localisation, localise
from rov_hil.diagnose.logcheck import clock_words
from rov_hil.diagnose.parallel import fit_all
from rov_hil.diagnose.search import SetFit, TermSearch, fit_sets, prune, single, swap, term_search
from rov_hil.diagnose.segments import DEFAULT_DT_S, DEFAULT_SEGMENT_S, SegmentPlan, plan_segments
from rov_hil.diagnose.select import (
    MIN_IMPROVEMENT,
    NOTHING_LEFT_GAP,
    Decision,
    Score,
    decide,
    lowers_the_cost,
    score,
)
from rov_hil.diagnose.terms import ResidualForces, residual_forces
from rov_hil.errors import UserError
from rov_hil.model.effects import EXTRA_FORCE
from rov_hil.model.vehicle import Vehicle

REPLAY_DT_S = DEFAULT_DT_S  # replay step (20 ms): the gap it adds is far below sensor noise (tested)
# After the first effect, look for more (a real vehicle may miss a tether's drag *and* have a
# gyro bias), each against the model augmented so far, by the same naming rules.
MAX_FURTHER_EFFECTS = 2
# Either side of a detected change, the flight is left out of the replay: a segment across
# the change holds both physics, which no one vehicle replays (its held-out gap alone kept
# a right answer above the floor). The scan places the change within 1.3 s of the truth on
# the blind change family; 2 s either side covers that.
CHANGE_HOLE_S = 2.0


@dataclass(frozen=True)
class Options:
    """How a flight is diagnosed: segment length and replay step (s), every how many segments
    one is held out, the processes for the fits, and how many effects after the first."""

    segment_s: float = DEFAULT_SEGMENT_S
    dt_s: float = REPLAY_DT_S
    hold_out_every: int = 3
    workers: int = 2
    progress: bool = True
    max_further_effects: int = MAX_FURTHER_EFFECTS


@dataclass
class FurtherEffect:
    """An effect found after the first, against the model with the earlier ones added."""

    decision: Decision
    fit: CandidateFit
    candidate: Candidate
    scores: list[Score]
    fits: list[CandidateFit]
    gap_before: Gap
    gap_after: Gap


@dataclass
class Run:
    """One flight's diagnosis in progress: what each phase reads, and what it leaves for the
    next. `current` is the set of effects found so far (None: none); `cache` every set fitted
    against the nominal model, by its sorted effect names."""

    source: str
    vehicle: Vehicle
    options: Options
    data: FlightData
    plan: SegmentPlan
    ctx: Context
    nominal_train: Replay
    nominal_test: Replay
    progress: Callable[[float], None] = lambda percent: None
    timings_s: dict[str, float] = field(default_factory=dict)
    # phase_localise
    gap_before: Gap | None = None
    forces: ResidualForces | None = None  # the nominal model's residual forces (what the gap follows)
    before: Localisation | None = None
    # phase_library
    candidates: list[Candidate] = field(default_factory=list)
    unrevealed: dict[str, str] = field(default_factory=dict)
    fits: list[CandidateFit] = field(default_factory=list)
    scores: list[Score] = field(default_factory=list)
    decision: Decision | None = None
    promising: set[str] = field(default_factory=set)
    # the set, as the later phases change it
    current: SetFit | None = None
    cache: dict[tuple[str, ...], SetFit] = field(default_factory=dict)
    steps: dict[str, FurtherEffect] = field(default_factory=dict)  # effect -> the round that found it
    swapped_in: dict[str, str] = field(default_factory=dict)  # effect -> how the swap brought it in
    search: str = ""  # how the search for a further effect ended
    log: list[str] = field(default_factory=list)  # joint refits and pruning, in words
    terms: TermSearch | None = None  # the term search whose terms are kept (or the last one)
    left_terms: TermSearch | None = None  # the term search with the set in place: what is left, what it follows
    change_found: tuple[float, float] | None = None  # phase_change: (time, evidence) of a change in the residual

    @property
    def nothing_left(self) -> bool:
        """The nominal model agrees with the flight to the noise floor (within the margin)."""
        return self.gap_before.total <= NOTHING_LEFT_GAP

    def fit_many(self, ctx: Context, cands: list[Candidate], ntr: Replay, nte: Replay,
                 initial: list[np.ndarray] | None = None) -> list[CandidateFit]:
        return fit_all(ctx, cands, ntr, nte, self.options.workers, initial)

    def fit_sets(self, sets: list[list[tuple[Candidate, np.ndarray]]]) -> list[SetFit]:
        return fit_sets(self.ctx, self.nominal_train, self.nominal_test, sets, self.fit_many, self.data)

    def prune(self, current: SetFit) -> SetFit:
        pr = prune(self.ctx, self.nominal_train, self.nominal_test, current, self.cache, self.fit_many, self.data)
        self.log += pr.log
        return pr.final

    @contextmanager
    def timed(self, key: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings_s[key] = time.perf_counter() - t0


def phase_localise(run: Run) -> None:
    """The nominal model's held-out gap, where it is (DOF by regime) and the residual forces
    whose correlates say what it follows."""
    ctx = run.ctx
    run.gap_before = gap_of(run.nominal_test.stats, run.data)
    with run.timed("forces_s"):
        run.forces = residual_forces(run.data, run.vehicle, run.plan)
    run.before = localise(run.data, [(ctx.train, run.nominal_train.raw), (ctx.test, run.nominal_test.raw)],
                          run.plan.t0_s, run.plan.length_s)


def phase_change(run: Run) -> None:
    """When the nominal model's residual shows physics that changed during the flight
    (changes.detect_change), the flight around that time is left out (CHANGE_HOLE_S) and the
    nominal model replayed again on the segments either side, before any effect is fitted:
    every model is then compared on the same segments, none of them across the change."""
    found = detect_change(run.forces)
    if found is None:
        return
    run.change_found = found
    at_s, _ = found
    hole = (at_s - CHANGE_HOLE_S, at_s + CHANGE_HOLE_S)
    t_first = run.data.log.t0_s if run.data.log is not None else run.data.t_start_s
    note = (f"physics changes at {clock_words(at_s - t_first)}: {2 * CHANGE_HOLE_S:g} s around it are left out of "
            "the replay (a segment across the change would hold both)")
    data = replace(run.data, valid_s=subtract_spans(run.data.valid_s, [hole]), notes=[*run.data.notes, note])
    with run.timed("change_hole_s"):
        try:
            plan = plan_segments(data, length_s=run.plan.length_s, dt_s=run.plan.dt_s,
                                 hold_out_every=run.options.hold_out_every)
        except UserError:
            return  # too little flight either side: the change is fitted across its segment
        nominal = replay_nominal(data, run.vehicle, plan)
        if nominal is None:
            return
        run.data, run.plan = data, plan
        run.ctx, run.nominal_train, run.nominal_test = nominal
        phase_localise(run)


def phase_library(run: Run) -> None:
    """Every effect of the library fitted against the nominal model, scored held out, and
    the first named by the rules of select.decide (none when nothing is left to find)."""
    run.candidates, run.unrevealed = library(run.vehicle, run.data)
    if run.nothing_left:
        run.decision = Decision("none", None, [], f"the held-out gap ({run.gap_before.total:.2f} x noise) is within "
                                                  f"{100 * MIN_IMPROVEMENT:.0f}% of the noise floor")
        return
    ntr, nte = run.nominal_train, run.nominal_test
    with run.timed("candidates_s"):
        run.fits = fit_all(run.ctx, run.candidates, ntr, nte, run.options.workers,
                           on_chunk=lambda done, total: run.progress(20 + 50 * done / total))
    for f in run.fits:
        if f.failed and "no sensitivity" in f.failed:
            run.unrevealed.setdefault(f.effect, "this flight shows no sensitivity to it")
    run.scores = [score(f, ntr, nte, run.data) for f in run.fits]
    run.decision = decide(run.scores)
    for c, f, sc in zip(run.candidates, run.fits, run.scores):
        if sc.status == "fitted":
            run.cache[(c.key,)] = single(c, f, sc)
    run.current = run.cache.get((run.decision.chosen,)) if run.decision.chosen is not None else None
    # The further rounds try only the effects whose fit against the nominal model already
    # lowered its cost by more than their parameters' worth: a flight's second effect does
    # (tested on the two-effect blind set), and each round costs as many fits as it has
    # candidates.
    run.promising = {f.effect for f in run.fits if lowers_the_cost(f, ntr)}
    _changed_round(run)


def _changed_round(run: Run) -> None:
    """When the nominal model's residual shows physics that changed during the flight
    (changes.detect_change), each changeable effect fitted before and after that time; the
    best is named in place of the first name when it qualifies and cuts the gap the first
    name leaves by the naming margin."""
    if run.change_found is None:
        return
    at_s, evidence = run.change_found
    cands = [changed(c, at_s) for c in run.candidates if c.effect in CHANGEABLE]
    ntr, nte = run.nominal_train, run.nominal_test
    with run.timed("change_s"):
        fits = run.fit_many(run.ctx, cands, ntr, nte)
    scores = [score(f, ntr, nte, run.data) for f in fits]
    ok = [(c, f, sc) for c, f, sc in zip(cands, fits, scores) if sc.qualifies]
    run.log.append(f"the residual changes at {at_s:.1f} s (evidence {evidence:.0f}): "
                   + ("; ".join(f"{c.key} {sc.heldout_total:.2f} x noise" for c, _, sc in zip(cands, fits, scores))
                      or "nothing changeable to fit"))
    if not ok:
        return
    c, f, sc = min(ok, key=lambda x: x[2].heldout_total)
    run.cache[(c.key,)] = single(c, f, sc)
    if run.current is None or sc.heldout_total < (1.0 - MIN_IMPROVEMENT) * run.current.gap:
        was = f" (in place of {run.decision.chosen}, {run.current.gap:.2f})" if run.current is not None else ""
        run.current = run.cache[(c.key,)]
        run.decision = Decision(c.effect, c.effect, [], f"{c.effect} changing during the flight at {at_s:.1f} s cuts "
                                f"the held-out gap by {100 * sc.improvement:.0f}% (dBIC {sc.delta_bic:+.0f}){was}")


def phase_further(run: Run) -> None:
    """Further effects, each named against the model with the set so far; after each, the
    whole set refitted together against the nominal model; then the set pruned."""
    while run.current is not None and len(run.current.parts) <= run.options.max_further_effects:
        current = run.current
        if current.gap <= NOTHING_LEFT_GAP:
            run.search = (f"no further effect sought: the held-out gap ({current.gap:.2f} x noise) is within "
                          f"{100 * MIN_IMPROVEMENT:.0f}% of the noise floor")
            break
        with run.timed(f"further_{len(current.parts)}_s"):
            step = _further_effect(run, current)
        if isinstance(step, str):
            run.search = step
            break
        (joint_fit,) = run.fit_sets([list(zip(current.parts, current.thetas())) + [(step.candidate, step.fit.theta)]])
        run.steps[step.fit.effect] = step
        if not joint_fit.ok:
            run.search = f"{step.fit.effect} was found, but the set did not refit together ({joint_fit.fit.failed})"
            break
        run.log.append(f"{step.fit.effect} found against {' + '.join(current.effects)}; refitted together: "
                       f"held-out gap {joint_fit.gap:.2f} x noise")
        run.current = joint_fit
        run.cache[joint_fit.key] = joint_fit
    if run.current is not None and len(run.current.parts) > 1:
        run.current = run.prune(run.current)


def _further_effect(run: Run, current: SetFit) -> FurtherEffect | str:
    """One more round of the library against the vehicle with the set `current`, over the
    promising effects: the named effect, or why none was added."""
    found = list(current.effects)
    if not run.promising - set(found):
        return (
            "no further effect sought: no other effect lowered the nominal model's cost "
            "by more than its parameters' worth"
        )
    model = current.vehicle(run.vehicle)
    nominal = replay_nominal(run.data, model, run.plan)
    if nominal is None:
        return "no further effect sought: the augmented model does not run from this flight's states"
    ctx, ntr, nte = nominal
    cands = [c for c in library(model, run.data)[0] if c.effect not in found and c.effect in run.promising]
    if not cands:
        return "no further effect sought: every promising candidate is already in the model"
    fits = run.fit_many(ctx, cands, ntr, nte)
    scores = [score(f, ntr, nte, run.data) for f in fits]
    decision = decide(scores)
    if decision.effect in ("none", "ambiguous"):
        return f"searched for a further effect: {decision.effect} ({decision.reason})"
    fit = next(f for f in fits if f.effect == decision.chosen)
    cand = next(c for c in cands if c.effect == fit.effect)
    return FurtherEffect(decision, fit, cand, scores, fits, gap_of(nte.stats, run.data),
                         gap_of(fit.test.stats, run.data))


def phase_swap(run: Run) -> None:
    """A set of two or more that leaves the gap above the floor: each of its library
    effects replaced in turn by each promising one (search.swap); the set pruned again."""
    current = run.current
    if current is None or len(current.parts) <= 1 or current.gap <= NOTHING_LEFT_GAP:
        return
    with run.timed("swap_s"):
        pool = [(c, f.theta) for c, f in zip(run.candidates, run.fits) if f.effect in run.promising]
        sw = swap(run.ctx, run.nominal_train, run.nominal_test, current, pool, run.cache, run.fit_many, run.data)
        run.log += sw.log
        if sw.swapped:
            run.swapped_in.update(sw.swapped)
            swaps = "; ".join(sw.swapped.values())
            run.search = f"{run.search}; then {swaps}" if run.search else next(iter(sw.swapped.values()))
            run.current = run.prune(sw.final)


def phase_terms(run: Run) -> None:
    """The term search, when what the library found leaves a gap above the floor.

    The terms are sought against the nominal model first (an effect the library lacks is
    often "explained" in part by a wrong one, whose residual no longer shows the right
    term). When they do not bring the gap to the floor and a set was named, they are sought
    again with the set in place (the residual of the model with the set added: what the set
    leaves), and the set and those terms are refitted together and pruned. The options
    compete on the held-out gap alone (compete): no rule prefers the library's names or the
    found terms. (With the terms alone at the floor, nothing the set could add beats them:
    the search with the set in place is not run.)"""
    current = run.current
    left = current.gap if current is not None else run.gap_before.total
    if left <= NOTHING_LEFT_GAP:
        return
    with run.timed("terms_s"):
        options = [current] if current is not None else []
        found_by: dict[int, TermSearch] = {}  # option -> the search that found its terms
        alone = run.terms = _search(run, run.vehicle)
        if alone.qualifies:
            # Not in the cache: the terms found with the set in place are other terms of the
            # same effect name, which the set's pruning refits on their own.
            options.append(single(alone.candidate, alone.fit, alone.score))
            found_by[id(options[-1])] = alone
        if current is not None and min(o.gap for o in options) > NOTHING_LEFT_GAP:
            with_set = run.left_terms = _search(run, current.vehicle(run.vehicle), against=current)
            if not alone.qualifies:
                run.terms = with_set
            if with_set.qualifies:
                (joint_fit,) = run.fit_sets(
                    [list(zip(current.parts, current.thetas())) + [(with_set.candidate, with_set.fit.theta)]])
                if joint_fit.ok:
                    run.log.append(f"{' + '.join(current.effects)} and the terms found with them, refitted "
                                   f"together: held-out gap {joint_fit.gap:.2f} x noise")
                    run.cache[joint_fit.key] = joint_fit
                    options.append(run.prune(joint_fit))
                    found_by[id(options[-1])] = with_set
        if options:
            run.current = compete(options, run.log)
            if EXTRA_FORCE in run.current.effects:
                run.terms = found_by[id(run.current)]


def _search(run: Run, model: Vehicle, against: SetFit | None = None) -> TermSearch:
    """The term search against `model` (the nominal vehicle, or the one with the set
    `against` added), its outcome in the log."""
    if against is None:
        ts = term_search(run.data, run.plan, run.vehicle, run.vehicle, run.fit_many, run.ctx,
                         (run.nominal_train, run.nominal_test), run.forces)
        run.log.append(f"term search against the nominal model: {ts.reason}")
    else:
        ts = term_search(run.data, run.plan, run.vehicle, model, run.fit_many)
        run.log.append(f"term search with {' + '.join(against.effects)} in place: {ts.reason}")
    return ts


def compete(options: list[SetFit], log: list[str]) -> SetFit:
    """The option of lowest held-out gap; of those within the naming margin of it, the one
    with the fewest parts (a found term and a library effect count alike)."""
    best = min(options, key=lambda o: o.gap)
    close = [o for o in options if o.gap * (1.0 - MIN_IMPROVEMENT) <= best.gap]
    chosen = min(close, key=lambda o: (len(o.parts), o.gap))
    if len(options) > 1:
        log.append("compared on the held-out gap: " + "; ".join(
            f"{' + '.join(o.effects)} {o.gap:.2f} x noise" for o in options) + f"; kept {' + '.join(chosen.effects)}")
    return chosen


__all__ = ["FurtherEffect", "Options", "Run", "compete", "phase_further", "phase_library", "phase_localise",
           "phase_swap", "phase_terms"]
