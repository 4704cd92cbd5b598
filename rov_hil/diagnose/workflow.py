"""The model-gap workflow end to end: read, replay, localise, name, add, and measure again.

diagnose() reads the flight and replays the nominal model, then runs the phases of
rov_hil.diagnose.phases over one Run (localise, library search, further effects, swap, term
search); phase_report turns the Run into the Diagnosis that report.py writes out.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from rov_hil.diagnose.candidates import Candidate
from rov_hil.diagnose.changes import ChangePoint, change_point, is_changed
from rov_hil.diagnose.data import FlightData, prepare
from rov_hil.diagnose.fit import CandidateFit, Context, Replay, replay_nominal
from rov_hil.diagnose.follows import follows_words
from rov_hil.diagnose.gap import Gap, gap_of
from rov_hil.diagnose.joint import split_fit
from rov_hil.diagnose.localise import Localisation, localise
from rov_hil.diagnose.phases import (
    MAX_FURTHER_EFFECTS,
    REPLAY_DT_S,
    FurtherEffect,
    Options,
    Run,
    phase_change,
    phase_further,
    phase_library,
    phase_localise,
    phase_swap,
    phase_terms,
)
from rov_hil.diagnose.search import SetFit, TermSearch
from rov_hil.diagnose.segments import DEFAULT_SEGMENT_S, SegmentPlan, plan_segments
from rov_hil.diagnose.select import NOTHING_LEFT_GAP, Decision, Score, Verdict
from rov_hil.diagnose.terms import ResidualForces
from rov_hil.errors import UserError
from rov_hil.link.flightlog import Flight, read_flight
from rov_hil.model.effects import EXTRA_FORCE
from rov_hil.model.vehicle import Vehicle
from rov_hil.progress import Progress


@dataclass
class Diagnosis:
    """Everything a report needs about one diagnosed flight."""

    source: str
    vehicle: Vehicle
    augmented: Vehicle  # the vehicle with every effect kept
    data: FlightData
    plan: SegmentPlan
    ctx: Context
    nominal_train: Replay
    nominal_test: Replay
    candidates: list[Candidate]
    fits: list[CandidateFit]
    scores: list[Score]
    decision: Decision
    chosen: CandidateFit | None  # the first effect kept (the report's parameters)
    gap_before: Gap
    gap_after: Gap
    before: Localisation
    after: Localisation
    unrevealed: dict[str, str]
    verdict: Verdict
    headline: str  # where the gap is and what it follows: "sway: 19x noise, follows roll"
    left: str  # partial: how much the set explains, and what is left, where, and what it follows
    # the augmented model's replays (all effects kept): what "after" plots and gaps use
    after_train: Replay
    after_test: Replay
    forces: ResidualForces  # the nominal model's residual forces (what the gap follows)
    further: list[FurtherEffect] = field(default_factory=list)  # the effects kept after the first
    further_search: str = ""  # how the search for a further effect ended
    terms: TermSearch | None = None  # the term search, when it ran
    set_log: list[str] = field(default_factory=list)  # joint refits and pruning, in words
    final: SetFit | None = None  # every effect kept, fitted together
    change: ChangePoint | None = None  # physics that changed during the flight: when, from what to what
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def effects(self) -> list[str]:
        """Every effect added to the vehicle, in the order found."""
        first = [self.decision.chosen] if self.chosen is not None else []
        return first + [f.fit.effect for f in self.further]


def diagnose(flight_path: str | Path, vehicle: Vehicle, *, flight: Flight | None = None,
             segment_s: float = DEFAULT_SEGMENT_S, dt_s: float = REPLAY_DT_S, hold_out_every: int = 3,
             workers: int = 2, progress: bool = True, max_further_effects: int = MAX_FURTHER_EFFECTS) -> Diagnosis:
    """Run the whole workflow on one .tlog; raises UserError when the flight cannot be used.
    `flight`: the log already read (read_flight(flight_path)), so a caller that needs it too
    reads a long log once. The settings are Options' fields."""
    options = Options(segment_s=segment_s, dt_s=dt_s, hold_out_every=hold_out_every, workers=workers,
                      progress=progress, max_further_effects=max_further_effects)
    t0 = time.perf_counter()
    with Progress("diagnosing", 100.0, force=False) as bar:
        if not options.progress:
            bar.enabled = False
        run = _start(flight_path, vehicle, options, flight, bar)
        phase_localise(run)
        phase_change(run)
        phase_library(run)
        if not run.nothing_left:
            phase_further(run)
            phase_swap(run)
            phase_terms(run)
        bar.update(90)
        d = phase_report(run)
        bar.update(95)
    d.timings_s["total_s"] = time.perf_counter() - t0
    return d


def _start(flight_path: str | Path, vehicle: Vehicle, options: Options, flight: Flight | None,
           bar: Progress) -> Run:
    """Read the flight, plan its segments and replay the nominal model on them."""
    t0 = time.perf_counter()
    if flight is None:
        flight = read_flight(flight_path)
    data = prepare(flight, vehicle)
    for needed in ("roll_rad", "r_rad_s"):
        if needed not in data.channels:
            raise UserError(f"{flight_path}: {data.unavailable.get(needed, 'no attitude')}: nothing to compare")
    if len(data.servo_t_s) == 0:
        raise UserError(f"{flight_path}: no SERVO_OUTPUT_RAW: the thruster states to replay are unknown")
    if data.servo is not None and not data.servo.usable:
        raise UserError(data.servo.refusal(str(flight_path)))
    plan = plan_segments(data, length_s=options.segment_s, dt_s=options.dt_s, hold_out_every=options.hold_out_every)
    timings = {"read_s": time.perf_counter() - t0}
    bar.update(5)
    t1 = time.perf_counter()
    nominal = replay_nominal(data, vehicle, plan)
    if nominal is None:
        raise UserError(f"{flight_path}: the nominal model does not run from this flight's states")
    ctx, ntr, nte = nominal
    timings["nominal_s"] = time.perf_counter() - t1
    bar.update(20)
    return Run(str(flight_path), vehicle, options, data, plan, ctx, ntr, nte, progress=bar.update, timings_s=timings)


def phase_report(run: Run) -> Diagnosis:
    """The set as the report and the vehicle file take it: each effect's own fit, the
    verdict, the decision in words, where the gap is before and after."""
    current, data, plan, ctx = run.current, run.data, run.plan, run.ctx
    further: list[FurtherEffect] = []
    if current is not None:
        augmented = current.vehicle(run.vehicle)
        after_train, after_test = current.fit.train, current.fit.test
        part_fit = split_fit(current.cand, current.fit)
        chosen = part_fit[0]
        for part, pf in zip(current.parts[1:], part_fit[1:]):
            st = run.steps.get(part.effect)
            if part.effect in run.swapped_in:
                reason = run.swapped_in[part.effect]
            elif st is not None:
                reason = st.decision.reason
            elif part.effect == EXTRA_FORCE and run.terms:
                reason = run.terms.reason
            else:
                reason = ""
            further.append(FurtherEffect(Decision(part.effect, part.effect, [], reason), pf, part,
                                         st.scores if st else [], st.fits if st else [],
                                         st.gap_before if st else run.gap_before, gap_of(after_test.stats, data)))
    else:
        augmented, after_train, after_test, chosen = run.vehicle, run.nominal_train, run.nominal_test, None
    gap_after = gap_of(after_test.stats, data)
    verdict = _verdict(run)
    decision = run.decision
    if chosen is not None and chosen.effect != decision.chosen:
        why = (
            run.terms.reason
            if chosen.effect == EXTRA_FORCE and run.terms is not None
            else f"{chosen.effect} kept after refitting the set together and pruning"
        )
        decision = Decision(chosen.effect, chosen.effect, [], why)
    elif chosen is None and verdict is Verdict.UNEXPLAINED:
        why = decision.reason + (f"; {run.terms.reason}" if run.terms is not None else "")
        if current is None and decision.chosen is not None:
            why = f"{decision.chosen} was dropped when refitted with the found terms"
        decision = Decision("unexplained", None, [], why)
    after = localise(data, [(ctx.train, after_train.raw), (ctx.test, after_test.raw)], plan.t0_s, plan.length_s)
    return Diagnosis(
        source=run.source, vehicle=run.vehicle, augmented=augmented, data=data, plan=plan, ctx=ctx,
        nominal_train=run.nominal_train, nominal_test=run.nominal_test, candidates=run.candidates, fits=run.fits,
        scores=run.scores, decision=decision, chosen=chosen, gap_before=run.gap_before, gap_after=gap_after,
        before=run.before, after=after, unrevealed=run.unrevealed, verdict=verdict,
        headline=_headline(run.before, run.forces, run.gap_before), left=_left(run, verdict, after, gap_after),
        after_train=after_train, after_test=after_test,
        forces=run.forces, further=further, further_search=run.search, terms=run.terms, set_log=run.log,
        final=current, change=_change(run), timings_s=run.timings_s,
    )


def _verdict(run: Run) -> Verdict:
    """none: the nominal model is at the floor; unexplained: no library effect is kept (found
    terms, if any, are a proposal); partial: library effects are kept but the gap left is
    above the floor (within the naming margin); named (or ambiguous, when the first name was
    a tie): the kept set brings the gap to the floor."""
    if run.nothing_left:
        return Verdict.NONE
    kept = [p.effect for p in run.current.parts] if run.current is not None else []
    if not [e for e in kept if e != EXTRA_FORCE]:
        return Verdict.UNEXPLAINED
    if run.current.gap > NOTHING_LEFT_GAP:
        return Verdict.PARTIAL
    if run.decision.effect == "ambiguous" and run.decision.chosen in kept:
        return Verdict.AMBIGUOUS
    return Verdict.NAMED


def _change(run: Run) -> ChangePoint | None:
    """The physics that changed during the flight, if an effect kept changes."""
    if run.current is None:
        return None
    for part, theta in zip(run.current.parts, run.current.thetas()):
        if is_changed(part):
            return change_point(part, theta, run.data.log.t0_s if run.data.log is not None else run.data.t_start_s)
    return None


def _left(run: Run, verdict: Verdict, after: Localisation, gap_after: Gap) -> str:
    """What a partial set leaves: how much of the gap above the floor it explains, and where
    the rest is and what it follows (the residual forces with the set in place)."""
    if verdict is not Verdict.PARTIAL:
        return ""
    above = run.gap_before.total - 1.0
    share = (run.gap_before.total - gap_after.total) / above if above > 0 else 0.0
    forces = run.left_terms.forces if run.left_terms is not None else run.forces
    where = _headline(after, forces, gap_after)
    return (f"{' + '.join(run.current.effects)} explain {100 * share:.0f}% of the held-out gap above the noise "
            f"floor ({run.gap_before.total:.2f} -> {gap_after.total:.2f} x noise); left: {where}")


# A DOF's angle and the rate that integrates to it, as the sensors measure them.
_ANGLE_RATE = {"roll": ("roll_rad", "p_rad_s"), "pitch": ("pitch_rad", "q_rad_s"), "yaw": ("yaw_rad", "r_rad_s")}
SENSOR_RATIO = 3.0  # an angle this many times further off than its rate: the angle's sensor


def _headline(loc: Localisation, forces: ResidualForces, gap: Gap) -> str:
    """'sway: 19x noise, follows roll': the worst DOF of what is left, and what its force
    follows; an angle far off while its rate agrees is a sensor's error, not a force."""
    dofs = sorted(((v, k) for k, v in loc.dof_total.items() if v is not None), reverse=True)
    if not dofs:
        return ""
    gap_total, dof = dofs[0]
    angle, rate = _ANGLE_RATE.get(dof, (None, None))
    off, agree = gap.normalised.get(angle), gap.normalised.get(rate)
    if off is not None and agree is not None and off > SENSOR_RATIO * max(agree, 1.0):
        return (f"{dof}: {gap_total:.1f}x noise, the {angle.split('_')[0]} angle {off:.0f}x off while its rate agrees "
                f"({agree:.1f}x): a sensor's error, not a force")
    gap = gap_total
    follows = follows_words(forces, dof) if dof in forces.force else "its velocity is not measured"
    return f"{dof}: {gap:.0f}x noise, {follows}" if gap >= 10 else f"{dof}: {gap:.1f}x noise, {follows}"


__all__ = ["REPLAY_DT_S", "Diagnosis", "FurtherEffect", "Options", "Verdict", "diagnose"]
