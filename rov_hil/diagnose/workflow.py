"""The model-gap workflow end to end: read, replay, localise, name, add, and measure again."""

from __future__ import annotations

import multiprocessing
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rov_hil.diagnose.candidates import Candidate, library
from rov_hil.diagnose.data import FlightData, prepare
from rov_hil.diagnose.fit import CandidateFit, Context, Replay, fit_candidates, make_context, replay_frozen
from rov_hil.diagnose.follows import follows_words
from rov_hil.diagnose.gap import Gap, gap_of
from rov_hil.diagnose.joint import split_fit
from rov_hil.diagnose.localise import Localisation, localise
from rov_hil.diagnose.search import SetFit, TermSearch, fit_sets, prune, single, swap, term_search
from rov_hil.diagnose.segments import DEFAULT_DT_S, DEFAULT_SEGMENT_S, SegmentPlan, plan_segments
from rov_hil.diagnose.select import MIN_IMPROVEMENT, NOTHING_LEFT_GAP, Decision, Score, decide, lowers_the_cost, score
from rov_hil.diagnose.terms import ResidualForces, residual_forces
from rov_hil.errors import UserError
from rov_hil.link.flightlog import Flight, read_flight
from rov_hil.model.effects import EXTRA_FORCE
from rov_hil.model.vehicle import Vehicle
from rov_hil.progress import Progress

REPLAY_DT_S = DEFAULT_DT_S  # replay step (20 ms): the gap it adds is far below sensor noise (tested)
# After the first effect, look for more (a real vehicle may miss a tether's drag *and* have a
# gyro bias), each against the model augmented so far, by the same naming rules.
MAX_FURTHER_EFFECTS = 2


@dataclass(frozen=True)
class Options:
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
class Diagnosis:
    """Everything a report needs about one diagnosed flight."""

    source: str
    vehicle: Vehicle
    augmented: Vehicle
    data: FlightData
    plan: SegmentPlan
    ctx: Context
    nominal_train: Replay
    nominal_test: Replay
    candidates: list[Candidate]
    fits: list[CandidateFit]
    scores: list[Score]
    decision: Decision
    chosen: CandidateFit | None
    gap_before: Gap
    gap_after: Gap
    before: Localisation
    after: Localisation
    unrevealed: dict[str, str]
    timings_s: dict[str, float] = field(default_factory=dict)
    further: list[FurtherEffect] = field(default_factory=list)
    # the augmented model's replays (all effects found): what "after" plots and gaps use
    after_train: Replay | None = None
    after_test: Replay | None = None
    further_search: str = ""  # how the search for a further effect ended
    # The verdict: "named" (library effects explain the flight), "none" (the nominal model
    # agrees to the noise floor), "ambiguous", or "unexplained" (the gap stays above the
    # floor and no library effect or set closes it: found terms, if any, are a proposal).
    verdict: str = ""
    headline: str = ""  # where the gap is and what it follows: "sway: 19x noise, follows roll"
    forces: ResidualForces | None = None  # the nominal model's residual forces (what the gap follows)
    terms: TermSearch | None = None  # the term search, when it ran
    set_log: list[str] = field(default_factory=list)  # joint refits and pruning, in words
    final: SetFit | None = None  # every effect kept, fitted together

    @property
    def effects(self) -> list[str]:
        """Every effect added to the vehicle, in the order found."""
        first = [self.decision.chosen] if self.chosen is not None else []
        return first + [f.fit.effect for f in self.further]


_POOL_ARGS: dict = {}


def _chunk_worker(i: int) -> tuple[int, list[CandidateFit] | str]:
    ctx, cands, chunks, ntr, nte, initial = _POOL_ARGS["args"]
    try:
        return i, fit_candidates(ctx, [cands[j] for j in chunks[i]], ntr, nte,
                                 initial=None if initial is None else [initial[j] for j in chunks[i]])
    except Exception as exc:
        return i, f"{type(exc).__name__}: {exc}"


def _failed(c: Candidate, why: str) -> CandidateFit:
    return CandidateFit(c.effect, c.params, np.array(c.start), np.full((c.k, 2), np.nan),
                        dict.fromkeys(c.params, False), None, None, failed=why)


def _chunks(cands: list[Candidate], m: int, n: int) -> list[list[int]]:
    """Greedy split by replay columns (1 + parameters + corrections) into n balanced chunks."""
    load = [0] * n
    out: list[list[int]] = [[] for _ in range(n)]
    for i in sorted(range(len(cands)), key=lambda j: -cands[j].k):
        b = min(range(n), key=lambda j: load[j])
        out[b].append(i)
        load[b] += 1 + cands[i].k + m
    return [c for c in out if c]


def _fit_all(ctx: Context, cands: list[Candidate], ntr: Replay, nte: Replay, workers: int,
             on_chunk, initial: list[np.ndarray] | None = None) -> list[CandidateFit]:
    m = ctx.nuis.m
    parallel = workers > 1 and not multiprocessing.current_process().daemon and len(cands) > 1
    if not parallel:
        chunks = _chunks(cands, m, min(len(cands), 3))
        fits: dict[int, CandidateFit] = {}
        for n, chunk in enumerate(chunks):
            _POOL_ARGS["args"] = (ctx, cands, chunks, ntr, nte, initial)
            try:
                _, result = _chunk_worker(n)
            finally:
                _POOL_ARGS.clear()
            for j in chunk:
                fits[j] = _failed(cands[j], result) if isinstance(result, str) else result[chunk.index(j)]
            on_chunk(n + 1, len(chunks))
        return [fits[j] for j in range(len(cands))]
    chunks = _chunks(cands, m, min(len(cands), 2 * workers))
    _POOL_ARGS["args"] = (ctx, cands, chunks, ntr, nte, initial)
    fits = {}
    try:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            for done, (i, result) in enumerate(pool.imap_unordered(_chunk_worker, range(len(chunks))), 1):
                for j in chunks[i]:
                    fits[j] = _failed(cands[j], result) if isinstance(result, str) else result[chunks[i].index(j)]
                on_chunk(done, len(chunks))
    finally:
        _POOL_ARGS.clear()
    return [fits[j] for j in range(len(cands))]


def diagnose(flight_path: str | Path, vehicle: Vehicle, options: Options = Options(), *,
             flight: Flight | None = None) -> Diagnosis:
    """Run the whole workflow on one .tlog; raises UserError when the flight cannot be used.
    `flight`: the log already read (read_flight(flight_path)), so a caller that needs it too
    reads a long log once."""
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    with Progress("diagnosing", 100.0, force=False) as bar:
        if not options.progress:
            bar.enabled = False
        if flight is None:
            flight = read_flight(flight_path)
        data = prepare(flight, vehicle)
        for needed in ("roll_rad", "r_rad_s"):
            if needed not in data.channels:
                raise UserError(f"{flight_path}: {data.unavailable.get(needed, 'no attitude')}: nothing to compare")
        if len(data.servo_t_s) == 0:
            raise UserError(f"{flight_path}: no SERVO_OUTPUT_RAW: the thruster states to replay are unknown")
        plan = plan_segments(data, length_s=options.segment_s, dt_s=options.dt_s,
                             hold_out_every=options.hold_out_every)
        ctx = make_context(data, vehicle, plan)
        timings["read_s"] = time.perf_counter() - t0
        bar.update(5)

        t1 = time.perf_counter()
        ntr = replay_frozen(ctx, "train", [(None, None)])[0]
        bar.update(12)
        nte = replay_frozen(ctx, "test", [(None, None)])[0]
        if isinstance(ntr, Exception) or isinstance(nte, Exception):
            raise UserError(f"{flight_path}: the nominal model does not run from this flight's states")
        timings["nominal_s"] = time.perf_counter() - t1
        bar.update(20)

        t2 = time.perf_counter()
        cands, unrevealed = library(vehicle, data)
        gap_before = gap_of(nte.stats, data)

        def fit_many(c_ctx, c_cands, c_ntr, c_nte, initial):
            return _fit_all(c_ctx, c_cands, c_ntr, c_nte, options.workers, lambda d, n: None, initial)

        t_rf = time.perf_counter()
        forces = residual_forces(data, vehicle, plan)
        timings["forces_s"] = time.perf_counter() - t_rf
        cache: dict[tuple[str, ...], SetFit] = {}
        further: list[FurtherEffect] = []
        steps: dict[str, FurtherEffect] = {}
        search, log = "", []
        swapped_in: dict[str, str] = {}  # effect -> how the swap step brought it in
        terms: TermSearch | None = None
        if gap_before.total <= NOTHING_LEFT_GAP:
            # The nominal model agrees with the flight to the noise floor: nothing to name.
            fits, scores = [], []
            decision = Decision("none", None, [], f"the held-out gap ({gap_before.total:.2f} x noise) is within "
                                                  f"{100 * MIN_IMPROVEMENT:.0f}% of the noise floor")
            current: SetFit | None = None
            bar.update(90)
        else:
            fits = _fit_all(ctx, cands, ntr, nte, options.workers, lambda d, n: bar.update(20 + 50 * d / n))
            timings["candidates_s"] = time.perf_counter() - t2
            for f in fits:
                if f.failed and "no sensitivity" in f.failed:
                    unrevealed.setdefault(f.effect, "this flight shows no sensitivity to it")
            scores = [score(f, ntr, nte, data) for f in fits]
            decision = decide(scores)
            for c, f, sc in zip(cands, fits, scores):
                if sc.status == "fitted":
                    cache[(c.effect,)] = single(c, f, sc)
            current = cache.get((decision.chosen,)) if decision.chosen is not None else None
            # The further rounds try only the effects whose fit against the nominal model
            # already lowered its cost by more than their parameters' worth: a flight's
            # second effect does (tested on the two-effect blind set), and each round costs
            # as many fits as it has candidates.
            promising = {f.effect for f in fits if lowers_the_cost(f, ntr)}
            # Further effects, each against the model with the set so far; after each, the
            # whole set is refitted together against the nominal model.
            while current is not None and len(current.parts) <= options.max_further_effects:
                if current.gap <= NOTHING_LEFT_GAP:
                    search = (f"no further effect sought: the held-out gap ({current.gap:.2f} x noise) is within "
                              f"{100 * MIN_IMPROVEMENT:.0f}% of the noise floor")
                    break
                t3 = time.perf_counter()
                step = _further_effect(data, plan, current.vehicle(vehicle), list(current.effects), options,
                                       promising)
                timings[f"further_{len(current.parts)}_s"] = time.perf_counter() - t3
                if isinstance(step, str):
                    search = step
                    break
                parts = list(zip(current.parts, current.thetas())) + [(step.candidate, step.fit.theta)]
                (joint_fit,) = fit_sets(ctx, ntr, nte, [parts], fit_many, data)
                steps[step.fit.effect] = step
                if not joint_fit.ok:
                    search = f"{step.fit.effect} was found, but the set did not refit together ({joint_fit.fit.failed})"
                    break
                log.append(f"{step.fit.effect} found against {' + '.join(current.effects)}; refitted together: "
                           f"held-out gap {joint_fit.gap:.2f} x noise")
                current = joint_fit
                cache[tuple(sorted(current.effects))] = current
            if current is not None and len(current.parts) > 1:
                pr = prune(ctx, ntr, nte, current, cache, fit_many, data)
                current, log = pr.final, log + pr.log
            if current is not None and len(current.parts) > 1 and current.gap > NOTHING_LEFT_GAP:
                t5 = time.perf_counter()
                pool = [(c, f.theta) for c, f in zip(cands, fits) if f.effect in promising]
                sw = swap(ctx, ntr, nte, current, pool, cache, fit_many, data)
                log += sw.log
                if sw.swapped:
                    swapped_in.update(sw.swapped)
                    swaps = "; ".join(sw.swapped.values())
                    search = f"{search}; then {swaps}" if search else next(iter(sw.swapped.values()))
                    pr = prune(ctx, ntr, nte, sw.final, cache, fit_many, data)
                    current, log = pr.final, log + pr.log
                timings["swap_s"] = time.perf_counter() - t5
            # The term search: when what the library found leaves a gap above the floor. The
            # terms are sought against the nominal model (an effect the library lacks is often
            # "explained" in part by a wrong one, whose residual no longer shows the right
            # term), and replace the library's set only if they close the gap better by the
            # margin; the library's effects then get a chance to stay beside them (refit, prune).
            left = current.gap if current is not None else gap_before.total
            if left > NOTHING_LEFT_GAP:
                t4 = time.perf_counter()
                to_beat = None if current is None else (1 - MIN_IMPROVEMENT) * left
                terms = term_search(data, plan, vehicle, vehicle, fit_many, ctx, (ntr, nte), forces, to_beat=to_beat)
                log.append(f"term search: {terms.reason}")
                if terms.qualifies and (to_beat is None or terms.score.heldout_total < to_beat):
                    alone = single(terms.candidate, terms.fit, terms.score)
                    cache[(EXTRA_FORCE,)] = alone
                    if current is None:
                        current = alone
                    elif alone.gap <= NOTHING_LEFT_GAP:
                        # Beside terms that leave the gap within the margin of the noise floor,
                        # no library effect can worsen it by the margin when dropped: the
                        # pruning would drop each, so the set is not refitted to find that out.
                        log.append(
                            f"the found terms alone leave {alone.gap:.2f} x noise, within "
                            f"{100 * MIN_IMPROVEMENT:.0f}% of the noise floor: "
                            f"{' + '.join(current.effects)} not kept beside them"
                        )
                        current = alone
                    else:
                        log.append(
                            f"the found terms alone leave {alone.gap:.2f} x noise against "
                            f"{left:.2f} with {' + '.join(current.effects)}"
                        )
                        parts = list(zip(current.parts, current.thetas())) + [(terms.candidate, terms.fit.theta)]
                        (joint_fit,) = fit_sets(ctx, ntr, nte, [parts], fit_many, data)
                        if joint_fit.ok and joint_fit.gap < alone.gap:
                            cache[tuple(sorted(joint_fit.effects))] = joint_fit
                            pr = prune(ctx, ntr, nte, joint_fit, cache, fit_many, data)
                            current, log = pr.final, log + pr.log
                        else:
                            current = alone
                elif terms.qualifies:
                    log.append(
                        f"the found terms leave {terms.score.heldout_total:.2f} x noise: not better than "
                        f"{left:.2f} with {' + '.join(current.effects)} by the margin; the library's set stays"
                    )
                timings["terms_s"] = time.perf_counter() - t4
            bar.update(90)

        # The set as the report and the vehicle file take it.
        if current is not None:
            augmented = current.vehicle(vehicle)
            after_train, after_test = current.fit.train, current.fit.test
            part_fit = split_fit(current.cand, current.fit)
            chosen = part_fit[0]
            for part, pf in zip(current.parts[1:], part_fit[1:]):
                st = steps.get(part.effect)
                reason = (
                    swapped_in[part.effect]
                    if part.effect in swapped_in
                    else st.decision.reason
                    if st is not None
                    else terms.reason
                    if part.effect == EXTRA_FORCE and terms
                    else ""
                )
                further.append(
                    FurtherEffect(
                        Decision(part.effect, part.effect, [], reason),
                        pf,
                        part,
                        st.scores if st else [],
                        st.fits if st else [],
                        st.gap_before if st else gap_before,
                        gap_of(after_test.stats, data),
                    )
                )
        else:
            augmented, after_train, after_test, chosen = vehicle, ntr, nte, None
        gap_after = gap_of(after_test.stats, data)
        kept = [p.effect for p in current.parts] if current is not None else []
        library_kept = [e for e in kept if e != EXTRA_FORCE]
        if gap_before.total <= NOTHING_LEFT_GAP:
            verdict = "none"
        elif library_kept:
            verdict = "ambiguous" if decision.effect == "ambiguous" and decision.chosen in library_kept else "named"
        else:
            verdict = "unexplained"
        if chosen is not None and chosen.effect != decision.chosen:
            why = (
                terms.reason
                if chosen.effect == EXTRA_FORCE and terms is not None
                else f"{chosen.effect} kept after refitting the set together and pruning"
            )
            decision = Decision(chosen.effect, chosen.effect, [], why)
        elif chosen is None and verdict == "unexplained":
            why = decision.reason + (f"; {terms.reason}" if terms is not None else "")
            if current is None and decision.chosen is not None:
                why = f"{decision.chosen} was dropped when refitted with the found terms"
            decision = Decision("unexplained", None, [], why)
        before = localise(data, [(ctx.train, ntr.raw), (ctx.test, nte.raw)], plan.t0_s, plan.length_s)
        after = localise(data, [(ctx.train, after_train.raw), (ctx.test, after_test.raw)], plan.t0_s, plan.length_s)
        headline = _headline(before, forces)
        bar.update(95)
    timings["total_s"] = time.perf_counter() - t0
    return Diagnosis(
        str(flight_path),
        vehicle,
        augmented,
        data,
        plan,
        ctx,
        ntr,
        nte,
        cands,
        fits,
        scores,
        decision,
        chosen,
        gap_before,
        gap_after,
        before,
        after,
        unrevealed,
        timings,
        further,
        after_train,
        after_test,
        search,
        verdict,
        headline,
        forces,
        terms,
        log,
        current,
    )


def _headline(loc: Localisation, forces: ResidualForces) -> str:
    """'sway: 19x noise, follows roll': the worst DOF of what is left, and what its force follows."""
    dofs = sorted(((v, k) for k, v in loc.dof_total.items() if v is not None), reverse=True)
    if not dofs:
        return ""
    gap, dof = dofs[0]
    follows = follows_words(forces, dof) if dof in forces.force else "its velocity is not measured"
    return f"{dof}: {gap:.0f}x noise, {follows}" if gap >= 10 else f"{dof}: {gap:.1f}x noise, {follows}"


def _further_effect(
    data: FlightData, plan: SegmentPlan, model: Vehicle, found: list[str], options: Options, promising: set[str]
) -> FurtherEffect | str:
    """One more round of the library against `model` (the vehicle with the effects found so
    far), over the `promising` effects: the named effect, or why none was added."""
    if not promising - set(found):
        return (
            "no further effect sought: no other effect lowered the nominal model's cost "
            "by more than its parameters' worth"
        )
    ctx = make_context(data, model, plan)
    ntr = replay_frozen(ctx, "train", [(None, None)])[0]
    nte = replay_frozen(ctx, "test", [(None, None)])[0]
    if isinstance(ntr, Exception) or isinstance(nte, Exception):
        return "no further effect sought: the augmented model does not run from this flight's states"
    cands = [c for c in library(model, data)[0] if c.effect not in found and c.effect in promising]
    if not cands:
        return "no further effect sought: every promising candidate is already in the model"
    fits = _fit_all(ctx, cands, ntr, nte, options.workers, lambda d, n: None)
    scores = [score(f, ntr, nte, data) for f in fits]
    decision = decide(scores)
    if decision.effect in ("none", "ambiguous"):
        return f"searched for a further effect: {decision.effect} ({decision.reason})"
    fit = next(f for f in fits if f.effect == decision.chosen)
    cand = next(c for c in cands if c.effect == fit.effect)
    return FurtherEffect(decision, fit, cand, scores, fits, gap_of(nte.stats, data), gap_of(fit.test.stats, data))


__all__ = ["Diagnosis", "FurtherEffect", "Options", "diagnose"]
