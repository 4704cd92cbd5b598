"""The blind test's families of flights as they really are (the bench and the tests draw them).

Each family makes one flight from a seed, blind to the diagnosis, and says what a right answer
is (judge):

- speed_thrust, swell, thruster_compass: effects outside the library (outside.py). Right: no
  library name kept; a found term that brings the held-out gap to the floor, or
  `unexplained` with the gap localised (for the compass, a sensor effect, no force term).
- change: a library effect that changes during the flight (weed on a propeller, a flooded
  float): the change found, its later value within 10%, at the right time (one segment).
- lossy, gapped, reboot, crowded, coarse: a library effect drawn as the one-effect blind run
  draws it, on a messy log (rov_hil.sim.messy). Right: named, each parameter within 10%
  (a current within 0.02 m/s), the gap at the floor; for a coarse actuator stream, that or
  the one-line refusal naming SERVO_OUTPUT_RAW's rate.

`scale` shrinks the drawn magnitude (the detection-limit curves): 1.0 is the blind run's.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from pathlib import Path

from rov_hil.diagnose.harness import HARNESS_EFFECTS, draw_effect, fly_hidden
from rov_hil.diagnose.outside import EXPECTED_TERMS, draw_outside, fly_outside
from rov_hil.model.effects import EFFECT_PARAMETERS, EXTRA_FORCE
from rov_hil.sim.messy import Mess

OUTSIDE_FAMILIES = ("speed_thrust", "swell", "thruster_compass")
LOG_FAMILIES = ("lossy", "gapped", "reboot", "crowded", "coarse")
FAMILIES = (*OUTSIDE_FAMILIES, "change", *LOG_FAMILIES)
PARAM_REL_TOL = 0.10
CURRENT_ABS_TOL_M_S = 0.02
CHANGE_DURATION_S = 240.0
# What changes mid-flight, and to what: (effect, its parameters after the change).
CHANGES = ("thruster_gain", "buoyancy_offset", "thruster_lag")


@dataclass
class FamilyFlight:
    """One family flight: where it is, and what the diagnosis should find."""

    family: str
    seed: int
    path: Path
    effect: str  # the library or outside effect flown
    parameters: dict[str, float]  # the truth (for a change: after it)
    before: dict[str, float] = field(default_factory=dict)  # a change: the values before it
    change_s: float | None = None  # a change: when, from the flight's start
    mess: Mess | None = None
    expected_terms: frozenset[str] = frozenset()


def _scaled(effect: str, drawn: dict[str, float], scale: float) -> dict[str, float]:
    neutral = EFFECT_PARAMETERS[effect]
    return {k: neutral[k] + scale * (v - neutral[k]) for k, v in drawn.items()}


def _mess(family: str, rng: random.Random, duration_s: float) -> Mess:
    if family == "lossy":
        return Mess(lose_fraction=rng.uniform(0.03, 0.25), seed=rng.randrange(10**6))
    if family == "gapped":
        n = rng.randint(1, 3)
        starts = sorted(rng.uniform(10.0, duration_s - 10.0) for _ in range(n))
        return Mess(gaps=tuple((a, rng.uniform(0.5, 5.0)) for a in starts))
    if family == "reboot":
        return Mess(reboot_at_s=rng.uniform(0.3 * duration_s, 0.7 * duration_s), reboot_s=rng.uniform(1.0, 4.0))
    if family == "crowded":
        return Mess(crowd=True, seed=rng.randrange(10**6))
    if family == "coarse":
        return Mess(servo_rate_hz=rng.choice((1.0, 2.0, 4.0, 5.0, 10.0, 20.0)))
    raise ValueError(family)


def fly_family(family: str, seed: int, out: str | Path, *, duration_s: float = 120.0,
               scale: float = 1.0) -> FamilyFlight:
    """Fly one flight of `family` from `seed` into `out`."""
    out = Path(out)
    rng = random.Random(seed)
    if family in OUTSIDE_FAMILIES:
        drawn = draw_outside(family, random.Random(seed))
        params = {k: (v if k in ("period_s", "decay_m", "phase_rad") else
                      (1.0 / (scale / v) if k == "v0_m_s" else scale * v)) for k, v in drawn.items()}
        fly_outside(family, seed, out, duration_s=duration_s, params=params)
        return FamilyFlight(family, seed, out, family, params, expected_terms=frozenset(EXPECTED_TERMS[family]))
    if family == "change":
        effect = rng.choice(CHANGES)
        after = _scaled(effect, draw_effect(effect, rng), scale)
        at_s = rng.uniform(0.35 * CHANGE_DURATION_S, 0.65 * CHANGE_DURATION_S)
        fly_hidden("none", seed, out, duration_s=CHANGE_DURATION_S, change=(at_s, {effect: after}))
        before = {k: EFFECT_PARAMETERS[effect][k] for k in after}
        return FamilyFlight(family, seed, out, effect, after, before, at_s)
    effect = rng.choice(HARNESS_EFFECTS)
    mess = _mess(family, rng, duration_s)
    drawn = draw_effect(effect, random.Random(seed))
    flown = fly_hidden(effect, seed, out, duration_s=duration_s, params=_scaled(effect, drawn, scale), mess=mess)
    return FamilyFlight(family, seed, out, effect, flown.parameters, mess=mess)


def _params_ok(effect: str, truth: dict[str, float], got: dict[str, float]) -> tuple[bool, dict[str, float]]:
    errors = {}
    for k, v in truth.items():
        if k not in got:
            errors[k] = float("inf")
        elif effect == "current":
            errors[k] = abs(got[k] - v)
        else:
            errors[k] = abs(got[k] - v) / abs(v) if v else abs(got[k])
    tol = CURRENT_ABS_TOL_M_S if effect == "current" else PARAM_REL_TOL
    return all(e <= tol for e in errors.values()), errors


def judge(ff: FamilyFlight, d=None, refusal: str = "") -> tuple[bool, str]:
    """Whether the diagnosis `d` (or the refusal, a UserError's text) is right for the
    flight, and the outcome in words."""
    from rov_hil.diagnose.select import NOTHING_LEFT_GAP, Verdict

    if d is None:
        ok = ff.family == "coarse" and "SERVO_OUTPUT_RAW" in refusal and "Hz" in refusal
        return ok, f"refused: {refusal}"
    library = [e for e in d.effects if e != EXTRA_FORCE]
    fits = {f.effect: f for f in [d.chosen, *(x.fit for x in d.further)] if f is not None}
    at_floor = d.gap_after.total <= NOTHING_LEFT_GAP
    if ff.family in OUTSIDE_FAMILIES:
        if library:
            return False, f"wrong library name {library} ({d.verdict.value})"
        terms = fits.get(EXTRA_FORCE)
        if terms is not None:
            if ff.family == "thruster_compass":
                return False, f"a force term kept for a sensor effect: {list(terms.params)}"
            right = set(terms.params) & ff.expected_terms
            return bool(at_floor and right), f"terms {list(terms.params)} at {d.gap_after.total:.2f} x noise"
        return bool(d.headline), f"unexplained, no term: {d.headline}"
    fit = fits.get(ff.effect)
    if fit is None:
        return False, f"{d.verdict.value} {d.effects}, not {ff.effect}"
    got = dict(zip(fit.params, map(float, fit.theta)))
    ok, errors = _params_ok(ff.effect, ff.parameters, got)
    worst = max(errors.values()) if errors else 0.0
    words = f"{d.verdict.value} {d.effects}, worst parameter error {worst:.3f}, gap {d.gap_after.total:.2f}"
    if ff.family == "change":
        if d.change is None or d.change.effect != ff.effect:
            return False, words + "; no change found"
        when = abs(d.change.at_s - (d.data.log.t0_s if d.data.log else 0.0) - ff.change_s)
        words += f"; change {d.change.words()} ({when:.1f} s off)"
        ok = ok and when <= 2 * d.plan.length_s + 1.0
    return bool(ok and at_floor and d.verdict in (Verdict.NAMED, Verdict.AMBIGUOUS)), words


__all__ = ["FAMILIES", "FamilyFlight", "fly_family", "judge"]
