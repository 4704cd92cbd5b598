"""Effects fitted together: a joint candidate of several effects, and the found terms as one.

After each effect is added, every effect found so far is refitted together (what an earlier
one absorbed of a later one is given back), and before reporting, each is dropped in turn:
only those whose removal worsens the held-out gap by the naming margin are kept. A joint
candidate is one Candidate whose parameter vector is the parts' vectors end to end; the
machinery that fits one effect fits it unchanged.

The terms a sparse regression proposes (rov_hil.diagnose.regression) become a candidate of the
generic `[effects.extra_force]` effect: its parameters are the terms' coefficients, from
zero (the vehicle file's value), with a plausible size from the regression's estimate.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from rov_hil.diagnose.candidates import Candidate
from rov_hil.diagnose.regression import TermFit
from rov_hil.model.effects import EXTRA_FORCE
from rov_hil.model.force_terms import SETTINGS, is_setting
from rov_hil.model.vehicle import Vehicle


@dataclass(frozen=True)
class JointCandidate(Candidate):
    """Several effects as one candidate: parameters end to end, each part applied in turn."""

    parts: tuple[Candidate, ...] = ()

    @property
    def offsets(self) -> list[int]:
        out, k = [], 0
        for p in self.parts:
            out.append(k)
            k += p.k
        return out

    def split(self, theta) -> list[np.ndarray]:
        theta = np.asarray(theta, dtype=float)
        return [theta[o:o + p.k] for o, p in zip(self.offsets, self.parts)]

    def vehicle(self, base: Vehicle, theta) -> Vehicle:
        v = base
        for part, th in zip(self.parts, self.split(theta)):
            v = part.vehicle(v, th)
        return v

    def change_times(self) -> tuple[float, ...]:
        return tuple(sorted({t for p in self.parts for t in p.change_times()}))

    def vehicle_at(self, base: Vehicle, theta, t_s: float) -> Vehicle:
        v = base
        for part, th in zip(self.parts, self.split(theta)):
            v = part.vehicle_at(v, th, t_s)
        return v

    def tied(self, tie: np.ndarray) -> JointCandidate:
        tie = np.asarray(tie, dtype=int)
        if not (tie >= 0).any():
            return self
        parts = []
        for o, p in zip(self.offsets, self.parts):
            own = tie[o:o + p.k]
            parts.append(p.tied(np.where(own >= 0, own - o, -1)))
        return dataclasses.replace(self, parts=tuple(parts))


def joint(parts: list[Candidate]) -> Candidate:
    """One candidate fitting every part together (a single part is itself)."""
    if len(parts) == 1:
        return parts[0]
    ties, k = [], 0
    for p in parts:
        ties += [j + k if j >= 0 else -1 for j in (p.ties or (-1,) * p.k)]
        k += p.k
    params = tuple(f"{p.effect}.{n}" if p.effect != EXTRA_FORCE else n for p in parts for n in p.params)
    cat = lambda name: tuple(v for p in parts for v in getattr(p, name))  # noqa: E731
    return JointCandidate("+".join(p.effect for p in parts), params, cat("start"), cat("lo"), cat("hi"), cat("step"),
                          cat("plausible"), lambda th: {}, ties=tuple(ties), parts=tuple(parts))


def extra_force_candidate(base: Vehicle, fits: list[TermFit]) -> Candidate:
    """The found terms as an [effects.extra_force] candidate (coefficients from the vehicle
    file's values, zero unless it already carries them)."""
    names, start, lo, hi, step, plausible = [], [], [], [], [], []
    for f in fits:
        for term, c, (a, b) in zip(f.terms, f.coef, f.ci95):
            key = f"{f.dof}.{term}"
            size = max(abs(float(c)), 0.5 * abs(float(b - a)), 1e-6)
            s0 = base.effects.get(EXTRA_FORCE, key)
            names.append(key)
            start.append(s0)
            bound = max(10.0 * size, 1e-3)
            lo.append(s0 - bound)
            hi.append(s0 + bound)
            step.append(max(0.01 * size, 1e-7))
            plausible.append(size)
    # A swell's sine and cosine are one wave whose phase the pair carries: the regression's
    # one-standard-error rule may keep one alone, the replay fits both.
    for i, key in enumerate(list(names)):
        dof, _, term = key.partition(".")
        partner = f"{dof}.{'swell_cos' if term == 'swell_sin' else 'swell_sin'}"
        if term in ("swell_sin", "swell_cos") and partner not in names:
            s0 = base.effects.get(EXTRA_FORCE, partner)
            names.append(partner)
            start.append(s0)
            lo.append(s0 - (hi[i] - start[i]))
            hi.append(s0 + (hi[i] - start[i]))
            step.append(step[i])
            plausible.append(plausible[i])
    settings = {k: v for f in fits for k, v in f.settings.items()}
    keys = tuple(names)
    return Candidate(EXTRA_FORCE, keys, tuple(start), tuple(lo), tuple(hi), tuple(step), tuple(plausible),
                     _term_table(keys, settings), note="terms proposed by the sparse regression of the residual forces")


# How far the replay may move a swell setting from its estimate (a share of it).
SETTING_FREEDOM = {"swell.period_s": 0.03, "swell.decay_m": 0.5}


def with_free_swell(cand: Candidate, theta) -> Candidate:
    """The fitted terms `cand` (at theta) with the swell's period and decay free beside them,
    from their estimates: the spectrum's period is good to a few thousandths, and a period
    off by one drifts the wave's phase over a long flight by more than its noise allows. The
    coefficients start at their fit (at zero amplitude the settings would show nothing)."""
    settings = {k: v for k, v in cand.to_effect(np.asarray(theta, dtype=float)).items() if is_setting(k)}
    names, start = list(cand.params), [float(v) for v in theta]
    lo, hi, step, plausible = list(cand.lo), list(cand.hi), list(cand.step), list(cand.plausible)
    for key, value in settings.items():
        rel, (low, high) = SETTING_FREEDOM[key], SETTINGS[key]
        names.append(key)
        start.append(value)
        lo.append(max(value * (1.0 - rel), low))
        hi.append(min(value * (1.0 + rel), high))
        step.append(value * rel * 1e-2)
        plausible.append(value * rel)
    keys = tuple(names)
    return dataclasses.replace(cand, params=keys, start=tuple(start), lo=tuple(lo), hi=tuple(hi), step=tuple(step),
                               plausible=tuple(plausible), to_effect=_term_table(keys, settings), ties=())


def _has_swell(keys) -> bool:
    return any(k.endswith(("swell_sin", "swell_cos")) for k in keys)


def _term_table(keys: tuple[str, ...], settings: dict[str, float]):
    """theta -> the [effects.extra_force] table: the coefficients (and the swell's settings
    the replay refines), and the swell's other settings when a swell term is among them."""
    fixed = {k: v for k, v in settings.items() if k not in keys} if _has_swell(keys) else {}
    return lambda th: {k: float(v) for k, v in zip(keys, th)} | fixed


def extra_force_candidate_from(cand: Candidate, keep: list[int]) -> Candidate:
    """The extra_force candidate with only the parameters `keep` (indices)."""
    pick = lambda name: tuple(getattr(cand, name)[i] for i in keep)  # noqa: E731
    keys = pick("params")
    settings = {k: v for k, v in cand.to_effect(np.array(cand.start)).items() if is_setting(k)}
    return Candidate(EXTRA_FORCE, keys, pick("start"), pick("lo"), pick("hi"), pick("step"), pick("plausible"),
                     _term_table(keys, settings), note=cand.note)


def part_fits(cand: Candidate, theta) -> list[tuple[Candidate, np.ndarray]]:
    """(part, its parameters) of a fitted joint candidate (or the candidate itself)."""
    if isinstance(cand, JointCandidate):
        return list(zip(cand.parts, cand.split(theta)))
    return [(cand, np.asarray(theta, dtype=float))]


__all__ = ["JointCandidate", "extra_force_candidate", "joint", "part_fits"]


def split_fit(cand: Candidate, fit) -> list:
    """Per-part CandidateFit of a fitted joint candidate (the joint's replays shared): what
    the report and the vehicle file take for each effect of the set."""
    from rov_hil.diagnose.fit import CandidateFit

    if not isinstance(cand, JointCandidate):
        return [fit]
    out = []
    for o, part in zip(cand.offsets, cand.parts):
        names = fit.params[o:o + part.k]
        own = dict(zip(names, part.params))  # joint name -> the part's own name
        out.append(CandidateFit(
            part.effect, part.params, np.array(fit.theta[o:o + part.k]), np.array(fit.ci95[o:o + part.k]),
            {own[n]: fit.revealed.get(n, False) for n in names}, fit.train, fit.test, fit.iterations, fit.seconds,
            fit.failed, list(fit.sensitivity[o:o + part.k]) if fit.sensitivity else [], fit.stopped_early,
            {own[n]: v for n, v in fit.snapped.items() if n in own},
            {own[n]: own.get(t, t) for n, t in fit.tied.items() if n in own}))
    return out
