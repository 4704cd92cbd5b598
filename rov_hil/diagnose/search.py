"""The set of effects a flight carries: joint refits, pruning, and the term search.

Forward selection names effects one at a time (rov_hil.diagnose.select, against the model with
the earlier ones added). Two things keep it honest:

- **Joint refit.** After each effect is added, every effect found so far is refitted
  together against the nominal model, from where each was found: what an earlier effect
  absorbed of a later one is given back.
- **Pruning.** Before reporting, each effect of the set is dropped in turn (the others
  refitted without it); one whose removal does not worsen the held-out gap by the naming
  margin goes. Of several that may go, the one whose removal costs least goes first (a
  found term and a library effect alike: they compete on the held-out gap alone).
- **Swap.** A set of two or more that still leaves the gap above the floor may hold a wrong
  first name in a right one's place (added mass for a thruster lag: both slow the response).
  Each of its library effects is replaced in turn by each effect that lowered the nominal
  model's cost on its own, the set refitted together; the best replacement is taken if it
  beats the set's held-out gap by the naming margin (and the set is pruned again).

When the set so found leaves a gap above the noise floor (by the naming margin), the term
search (rov_hil.diagnose.terms, rov_hil.diagnose.regression, rov_hil.diagnose.periodic)
proposes the missing force as a few catalogue terms; they are fitted as an
`[effects.extra_force]` candidate against the model with the set added, by the same replay
and the same naming rules as a library effect, and, if they qualify, join the set (jointly
refitted and pruned again).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rov_hil.diagnose.candidates import Candidate, variant_of
from rov_hil.diagnose.data import FlightData
from rov_hil.diagnose.fit import CandidateFit, Context, Replay, make_context, replay_frozen
from rov_hil.diagnose.gap import total_of
from rov_hil.diagnose.joint import extra_force_candidate, joint, with_free_swell
from rov_hil.diagnose.periodic import find_swell, with_swell
from rov_hil.diagnose.regression import TermFit, find_terms
from rov_hil.diagnose.segments import SegmentPlan
from rov_hil.diagnose.select import MIN_IMPROVEMENT, NOTHING_LEFT_GAP, Score, score
from rov_hil.diagnose.terms import ResidualForces, residual_forces
from rov_hil.model.effects import EXTRA_FORCE
from rov_hil.model.force_terms import is_setting
from rov_hil.model.vehicle import Vehicle

# A DOF's terms are proposed when they explain at least this share of its held-out residual
# force, and what they explain stands out of what sensor noise alone puts into it by this
# factor (the replay then decides whether they close the gap).
MIN_TERM_SHARE = 0.10
MIN_TERM_OVER_NOISE = 2.0

FitMany = Callable[[Context, list[Candidate], Replay, Replay, list[np.ndarray] | None], list[CandidateFit]]


@dataclass
class SetFit:
    """A set of effects fitted together against the nominal model, scored held out."""

    parts: tuple[Candidate, ...]  # one per effect, in the order found
    cand: Candidate  # the joint candidate
    fit: CandidateFit
    score: Score

    @property
    def effects(self) -> tuple[str, ...]:
        return tuple(p.effect for p in self.parts)

    @property
    def key(self) -> tuple[str, ...]:
        """The set's key in a cache of fitted sets: its parts' keys, sorted."""
        return tuple(sorted(p.key for p in self.parts))

    @property
    def gap(self) -> float:
        return self.score.heldout_total

    @property
    def ok(self) -> bool:
        return self.score.status == "fitted"

    def thetas(self) -> list[np.ndarray]:
        out, o = [], 0
        for p in self.parts:
            out.append(np.array(self.fit.theta[o : o + p.k]))
            o += p.k
        return out

    def vehicle(self, base: Vehicle) -> Vehicle:
        return self.cand.vehicle(base, self.fit.theta)


def single(cand: Candidate, fit: CandidateFit, sc: Score) -> SetFit:
    return SetFit((cand,), cand, fit, sc)


def fit_sets(
    ctx: Context,
    ntr: Replay,
    nte: Replay,
    sets: list[list[tuple[Candidate, np.ndarray]]],
    fit_many: FitMany,
    data: FlightData,
) -> list[SetFit]:
    """Fit each set of (candidate, starting values) jointly against the nominal model."""
    if not sets:
        return []
    cands = [joint([c for c, _ in s]) for s in sets]
    initial = [np.concatenate([np.asarray(th, dtype=float) for _, th in s]) for s in sets]
    fits = fit_many(ctx, cands, ntr, nte, initial)
    return [SetFit(tuple(c for c, _ in s), cand, f, score(f, ntr, nte, data)) for s, cand, f in zip(sets, cands, fits)]


@dataclass
class Pruning:
    final: SetFit
    log: list[str] = field(default_factory=list)
    swapped: dict[str, str] = field(default_factory=dict)  # effect swapped in -> why, in words


def prune(
    ctx: Context,
    ntr: Replay,
    nte: Replay,
    current: SetFit,
    cache: dict[tuple[str, ...], SetFit],
    fit_many: FitMany,
    data: FlightData,
) -> Pruning:
    """Drop, one at a time, effects whose removal does not worsen the held-out gap by the
    naming margin (the cheapest first); refit the rest each time."""
    log: list[str] = []
    while len(current.parts) > 1:
        alts: dict[str, SetFit] = {}
        missing = []
        for i, p in enumerate(current.parts):
            key = tuple(sorted(q.key for j, q in enumerate(current.parts) if j != i))
            if key in cache:
                alts[p.effect] = cache[key]
            else:
                thetas = current.thetas()
                missing.append((p.effect, [(q, thetas[j]) for j, q in enumerate(current.parts) if j != i]))
        for (effect, _), sf in zip(missing, fit_sets(ctx, ntr, nte, [m for _, m in missing], fit_many, data)):
            cache[sf.key] = sf
            alts[effect] = sf
        droppable = [(e, a) for e, a in alts.items() if a.ok and a.gap * (1.0 - MIN_IMPROVEMENT) < current.gap]
        for e, a in alts.items():
            log.append(f"without {e}: held-out gap {a.gap:.2f} (with it {current.gap:.2f})")
        if not droppable:
            break
        droppable.sort(key=lambda ea: ea[1].gap)
        effect, alt = droppable[0]
        log.append(
            f"dropped {effect}: without it the held-out gap is {alt.gap:.2f} x noise, "
            f"within {100 * MIN_IMPROVEMENT:.0f}% of {current.gap:.2f} with it"
        )
        current = alt
    return Pruning(current, log)


def swap(
    ctx: Context,
    ntr: Replay,
    nte: Replay,
    current: SetFit,
    pool: list[tuple[Candidate, np.ndarray]],
    cache: dict[tuple[str, ...], SetFit],
    fit_many: FitMany,
    data: FlightData,
) -> Pruning:
    """Each library effect of the set replaced in turn by each effect of `pool` (candidate,
    where its own fit ended) not in it, the new set refitted together; the best is taken if
    it beats the set's held-out gap by the naming margin.

    Forward selection commits to its first name: on a flight with thruster lag and a CB
    offset, added mass (which also slows the response) may come first and hold the lag's
    place, the lag then closing less than the margin of what is left. A set of two or more
    that leaves the gap far above the floor is the sign; the swap is the way out."""
    thetas = current.thetas()
    sets, keys, known = [], set(), []
    for i, part in enumerate(current.parts):
        if part.effect == EXTRA_FORCE:
            continue
        rest = [(q, thetas[j]) for j, q in enumerate(current.parts) if j != i]
        for cand, theta in pool:
            if cand.effect in current.effects:
                continue
            key = tuple(sorted([q.key for q, _ in rest] + [cand.key]))
            if key in keys:
                continue
            keys.add(key)
            if key in cache:
                known.append(cache[key])  # fitted as a set already
            else:
                sets.append(rest + [(cand, theta)])
    log: list[str] = []
    fitted = fit_sets(ctx, ntr, nte, sets, fit_many, data)
    for f in fitted:
        cache[f.key] = f
    fits = [f for f in fitted + known if f.ok]
    if not fits:
        return Pruning(current, log)
    best = min(fits, key=lambda f: f.gap)
    log.append(
        f"swaps tried: {len(keys)} sets; best {' + '.join(best.effects)} at {best.gap:.2f} x noise "
        f"against {current.gap:.2f} with {' + '.join(current.effects)}"
    )
    if best.gap < (1.0 - MIN_IMPROVEMENT) * current.gap:
        log.append(f"swapped to {' + '.join(best.effects)}: held-out gap {current.gap:.2f} -> {best.gap:.2f} x noise")
        out = [e for e in current.effects if e not in best.effects]
        why = {
            e: f"swapped in for {' + '.join(out)}: held-out gap {current.gap:.2f} -> {best.gap:.2f} x noise "
            f"with {' + '.join(best.effects)} refitted together"
            for e in best.effects
            if e not in current.effects
        }
        return Pruning(best, log, why)
    return Pruning(current, log)


@dataclass
class TermSearch:
    """What the term search proposed and how its candidate did against the model so far."""

    forces: ResidualForces
    fits: dict[str, TermFit]
    proposed: list[TermFit]
    candidate: Candidate | None = None
    fit: CandidateFit | None = None
    score: Score | None = None
    reason: str = ""
    dropped: list[str] = field(default_factory=list)  # proposed terms the replay showed no need of
    alternative: str = ""  # a DOF's alternative terms that replayed better, in words

    @property
    def qualifies(self) -> bool:
        return self.score is not None and self.score.qualifies


def term_search(
    data: FlightData,
    plan: SegmentPlan,
    base: Vehicle,
    model: Vehicle,
    fit_many: FitMany,
    ctx: Context | None = None,
    reps: tuple[Replay, Replay] | None = None,
    forces: ResidualForces | None = None,
    to_beat: float | None = None,
) -> TermSearch:
    """Propose terms for the residual forces of `model` (the vehicle with the effects found
    so far, or the nominal one) and fit them as an [effects.extra_force] candidate against it.
    `to_beat`: the held-out gap the terms must go under to replace what the library found
    (None: nothing found); only terms that do are refined by their alternatives."""
    bias = variant_of(model).gyro_bias_rad_s
    rf = forces if forces is not None else residual_forces(data, model, plan, gyro_bias_rad_s=bias)
    swell = find_swell(rf)
    if swell is not None:
        rf = with_swell(rf, swell)
    fits = find_terms(rf)
    proposed = [
        f
        for f in fits.values()
        if f.terms
        and f.explained >= MIN_TERM_SHARE
        and f.explained_rms >= MIN_TERM_OVER_NOISE * rf.floor.get(f.dof, 0.0)
    ]
    out = TermSearch(rf, fits, proposed)
    if not proposed:
        out.reason = f"no catalogue term explains {100 * MIN_TERM_SHARE:.0f}% of any DOF's held-out residual force"
        return out
    ctx = ctx or make_context(data, model, plan)
    if reps is None:
        ntr = replay_frozen(ctx, "train", [(None, None)])[0]
        nte = replay_frozen(ctx, "test", [(None, None)])[0]
        if isinstance(ntr, Exception) or isinstance(nte, Exception):
            out.reason = "the model with the effects found does not run from this flight's states"
            return out
    else:
        ntr, nte = reps
    cand = extra_force_candidate(base, proposed)
    (fit,) = fit_many(ctx, [cand], ntr, nte, None)
    sc = score(fit, ntr, nte, data)
    if sc.qualifies and sc.heldout_total > NOTHING_LEFT_GAP and (to_beat is None or sc.heldout_total < to_beat):
        cand, fit, sc, out.alternative = _alternatives(ctx, data, base, proposed, cand, fit, sc, ntr, nte, fit_many)
    if sc.qualifies and cand.k > 1:
        cand, fit, sc, dropped = _prune_terms(ctx, data, cand, fit, sc, ntr, nte, fit_many)
        out.dropped = dropped
    if sc.qualifies and any(p.endswith(SWELL_KEYS) for p in cand.params):
        tuned = with_free_swell(cand, fit.theta)
        (tfit,) = fit_many(ctx, [tuned], ntr, nte, [np.array(tuned.start)])
        tsc = score(tfit, ntr, nte, data)
        if tsc.qualifies and tsc.heldout_total < sc.heldout_total:
            cand, fit, sc = tuned, tfit, tsc
    out.candidate, out.fit, out.score = cand, fit, sc
    s = out.score
    if s.status != "fitted":
        out.reason = f"the proposed terms could not be fitted ({out.fit.failed})"
    elif not s.qualifies:
        out.reason = (
            f"the proposed terms change the held-out gap by {-100 * s.improvement:+.0f}% "
            f"(dBIC {s.delta_bic:+.0f}): not by the {100 * MIN_IMPROVEMENT:.0f}% needed"
        )
    else:
        against = "the nominal model" if model is base else "the model with the effects found before"
        out.reason = (
            f"the found terms cut the held-out gap by {100 * s.improvement:.0f}% (dBIC {s.delta_bic:+.0f}) "
            f"against {against}"
        )
        if out.alternative:
            out.reason += f" ({out.alternative})"
        if out.dropped:
            out.reason += f" (proposed but not needed by the replay, dropped: {', '.join(out.dropped)})"
    return out


def _alternatives(
    ctx: Context,
    data: FlightData,
    base: Vehicle,
    proposed: list[TermFit],
    cand: Candidate,
    fit: CandidateFit,
    sc: Score,
    ntr: Replay,
    nte: Replay,
    fit_many: FitMany,
):
    """When the proposed terms leave the gap above the floor: each DOF's terms replaced in
    turn by that DOF's best support sharing none of them (or by its support with a speed
    product that the regression's margin turned down), all fitted by replay in one go; the
    lowest held-out gap wins (the regression scores the force on windows at the measured
    states, the replay what the force does, and the two can disagree). Returns the winner
    and, when an alternative won, what was swapped, in words."""
    trials = []
    for i, f in enumerate(proposed):
        for alt in (f.alternative, f.with_speed):
            if alt is not None:
                trials.append((f, alt, extra_force_candidate(base, proposed[:i] + [alt] + proposed[i + 1 :])))
    if not trials:
        return cand, fit, sc, ""
    fits = fit_many(ctx, [c for _, _, c in trials], ntr, nte, None)
    best = (cand, fit, sc, "")
    for (f, alt, c), af in zip(trials, fits):
        asc = score(af, ntr, nte, data)
        if asc.qualifies and asc.heldout_total < best[2].heldout_total:
            best = (
                c,
                af,
                asc,
                f"{f.dof}: {', '.join(alt.terms)} in place of {', '.join(f.terms)}, "
                f"held-out gap {asc.heldout_total:.2f} against {sc.heldout_total:.2f}",
            )
    return best


def _prune_terms(
    ctx: Context,
    data: FlightData,
    cand: Candidate,
    fit: CandidateFit,
    sc: Score,
    ntr: Replay,
    nte: Replay,
    fit_many: FitMany,
):
    """Drop the fitted terms whose removal does not worsen the held-out gap by the naming
    margin (each set to zero in turn, the others held: one lockstep replay for all), then
    refit what is left. The regression of the residual forces proposes what correlates; the
    replay keeps what the flight needs (a DOF whose residual is mostly the sensors' noise on
    the model's own terms proposes a term no replay notices)."""
    from rov_hil.diagnose.joint import extra_force_candidate_from

    groups, settings = _term_groups(cand.params)
    models = []
    for group in groups:
        th = np.array(fit.theta, dtype=float)
        th[group] = np.array(cand.start)[group]
        models.append((cand, th))
    reps = replay_frozen(ctx, "test", models, starts=(nte.eta,))
    kept_groups = []
    for rep in reps:
        without = total_of(rep.stats, data) if not isinstance(rep, Exception) else float("inf")
        kept_groups.append(without * (1.0 - MIN_IMPROVEMENT) >= sc.heldout_total)
    if all(kept_groups) or not any(kept_groups):
        return cand, fit, sc, []
    keep = [False] * cand.k
    for group, kept in zip(groups, kept_groups):
        for j in group:
            keep[j] = kept
    swell_kept = any(keep[j] for j, p in enumerate(cand.params) if p.endswith(SWELL_KEYS))
    for j in settings:
        keep[j] = swell_kept
    dropped = [p for p, k in zip(cand.params, keep) if not k]
    reduced = extra_force_candidate_from(cand, [i for i, k in enumerate(keep) if k])
    (refit,) = fit_many(ctx, [reduced], ntr, nte, [np.array([fit.theta[i] for i, k in enumerate(keep) if k])])
    rsc = score(refit, ntr, nte, data)
    if rsc.status != "fitted":
        return cand, fit, sc, []
    return reduced, refit, rsc, dropped


SWELL_KEYS = (".swell_sin", ".swell_cos")


def _term_groups(params: tuple[str, ...]) -> tuple[list[list[int]], list[int]]:
    """The terms pruned together (a DOF's swell sine and cosine are one wave whose phase the
    pair carries: dropping one alone leaves a wave of the wrong phase), and the swell's
    settings (not terms: kept while a swell term is)."""
    groups: list[list[int]] = []
    swell: dict[str, list[int]] = {}
    settings = []
    for j, p in enumerate(params):
        if is_setting(p):
            settings.append(j)
        elif p.endswith(SWELL_KEYS):
            dof = p.partition(".")[0]
            if dof not in swell:
                swell[dof] = []
                groups.append(swell[dof])
            swell[dof].append(j)
        else:
            groups.append([j])
    return groups, settings


def gap_total(rep: Replay, data: FlightData) -> float:
    return total_of(rep.stats, data)


__all__ = ["MIN_TERM_SHARE", "Pruning", "SetFit", "TermSearch", "fit_sets", "prune", "single", "swap", "term_search"]
