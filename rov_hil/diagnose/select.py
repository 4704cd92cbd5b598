"""Naming the effect: held-out error first, an information criterion as a second witness.

A candidate is a finding only if it cuts the held-out gap by a clear margin AND the training
fit's (quasi-)BIC says the extra parameters pay for themselves; `none` otherwise. Two candidates that
both qualify and explain the held-out data equally well (and the BIC cannot separate) are
reported as `ambiguous`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from rov_hil.diagnose.data import FlightData
from rov_hil.diagnose.fit import CandidateFit, Replay
from rov_hil.diagnose.gap import total_of

MIN_IMPROVEMENT = 0.15  # held-out total must fall by at least this fraction of the nominal's
# A held-out gap below this (in sensor-noise units) cannot fall by the naming margin without
# going under the noise floor: nothing is left to find.
NOTHING_LEFT_GAP = 1.0 / (1.0 - MIN_IMPROVEMENT)
MIN_BIC_EVIDENCE = 10.0  # "very strong" on Kass and Raftery's scale
AMBIGUITY = 0.05  # held-out totals within 5% of each other...
AMBIGUITY_BIC = 10.0  # ...and BICs within this of each other: the data cannot tell them apart


class Verdict(StrEnum):
    """What a diagnosis concludes about a flight (report.json's "verdict" is the value)."""

    NONE = "none"  # the nominal model agrees with the flight to the noise floor
    NAMED = "named"  # library effects (found terms beside them, if any) bring the gap to the floor
    AMBIGUOUS = "ambiguous"  # named, but the first effect ties with another: the flight cannot tell them apart
    # Library effects explain part of the gap, and what is left stays above the floor: the
    # report says how much they explain and what is left, where, and what it follows.
    PARTIAL = "partial"
    # No library effect is kept: found terms, if any, are a proposal (they may bring the gap
    # to the floor); without them the gap is left above the floor, localised.
    UNEXPLAINED = "unexplained"


@dataclass
class Score:
    """How one candidate did: held-out total, improvement on the nominal, AIC/BIC deltas."""

    effect: str
    status: str  # "fitted", "not revealed", "failed"
    heldout_total: float
    improvement: float  # 1 - heldout_total / nominal heldout total
    delta_aic: float
    delta_bic: float
    free_parameters: int
    note: str = ""

    @property
    def qualifies(self) -> bool:
        return (self.status == "fitted" and self.improvement >= MIN_IMPROVEMENT
                and self.delta_bic <= -MIN_BIC_EVIDENCE)


@dataclass
class Decision:
    """The verdict: an effect name, `none` or `ambiguous`, with the candidates behind it."""

    effect: str
    chosen: str | None  # the candidate whose fit is written to the vehicle file
    tied: list[str] = field(default_factory=list)
    reason: str = ""


def information_criteria(train: Replay, nominal_train: Replay, k: int) -> tuple[float, float]:
    """AIC and BIC of a candidate minus the nominal's, on the training segments.

    The fit's cost is -2 log-likelihood with the sensors' noise as the error scale (the fit's
    own objective). Residuals that the candidate leaves above the noise (correlated model
    error) are an overdispersion: its differences are divided by cost / cost-at-noise (as in
    QAIC), so a poorly fitting model cannot buy evidence with sheer sample count.
    """
    n = max(train.n_equiv, 2.0)
    dispersion = max(1.0, train.cost / n)
    d = (train.cost - nominal_train.cost) / dispersion
    return d + 2 * k, d + k * math.log(n)


def lowers_the_cost(fit: CandidateFit, nominal_train: Replay) -> bool:
    """Whether a fit lowered the training cost below the nominal model's by more than its
    parameters' BIC penalty, before the overdispersion scaling of information_criteria.

    A second effect of a flight shows so against the nominal model too: its own share of
    the residual goes whatever the first effect leaves. The scaled BIC would hide it (the
    first effect's large residual is the dispersion that divides it)."""
    if fit.failed or fit.train is None:
        return False
    k = free_parameters(fit)
    return nominal_train.cost - fit.train.cost > k * math.log(max(fit.train.n_equiv, 2.0))


def free_parameters(fit: CandidateFit) -> int:
    """The parameters a fit moved freely: revealed, not held at the vehicle file's value, not
    tied to a partner (what the information criteria charge for)."""
    return sum(1 for p, ok in fit.revealed.items() if ok and not fit.snapped.get(p, False) and p not in fit.tied)


def score(fit: CandidateFit, nominal_train: Replay, nominal_test: Replay, data: FlightData) -> Score:
    base = total_of(nominal_test.stats, data)
    k = free_parameters(fit)
    if fit.failed or fit.train is None or fit.test is None:
        status = "not revealed" if "no sensitivity" in fit.failed else "failed"
        return Score(fit.effect, status, base, 0.0, 0.0, 0.0, k, fit.failed)
    total = total_of(fit.test.stats, data)
    aic, bic = information_criteria(fit.train, nominal_train, k)
    return Score(fit.effect, "fitted", total, 1.0 - total / base if base > 0 else 0.0, aic, bic, k)


def decide(scores: list[Score]) -> Decision:
    """Apply the naming rules to the candidates' scores."""
    qualified = sorted((s for s in scores if s.qualifies), key=lambda s: s.heldout_total)
    if not qualified:
        best = min(scores, key=lambda s: s.heldout_total) if scores else None
        why = "no candidate beats the nominal model by a clear margin"
        if best is not None and best.status == "fitted":
            # The sign of the report's candidate table: the change of the held-out gap (- is smaller).
            why += (f" (best: {best.effect}, held-out gap {-100 * best.improvement:+.1f}% "
                    f"where -{100 * MIN_IMPROVEMENT:.0f}% is needed, dBIC {best.delta_bic:+.0f})")
        return Decision("none", None, [], why)
    top = qualified[0]
    tied = [s for s in qualified[1:]
            if s.heldout_total <= top.heldout_total * (1.0 + AMBIGUITY)
            and abs(s.delta_bic - top.delta_bic) < AMBIGUITY_BIC]
    if tied:
        names = [top.effect] + [s.effect for s in tied]
        return Decision("ambiguous", top.effect, names,
                        f"{' and '.join(names)} explain the held-out data equally well "
                        f"(held-out gaps within {100 * AMBIGUITY:.0f}%, BIC within {AMBIGUITY_BIC:.0f})")
    runner = qualified[1] if len(qualified) > 1 else None
    why = (f"{top.effect} cuts the held-out gap by {100 * top.improvement:.0f}% (dBIC {top.delta_bic:+.0f})")
    if runner is not None:
        why += f"; next best {runner.effect} leaves {runner.heldout_total / top.heldout_total:.2f}x its gap"
    return Decision(top.effect, top.effect, [], why)
