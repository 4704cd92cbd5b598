"""Physics that changes during the flight: one effect's parameters before and after a time.

Weed wraps a propeller at minute 3, a float floods: an effect takes one value before a time
and another after. Fitted over the whole flight it finds an average of the two, and a wrong
effect may fit that average better. The change shows in the nominal model's residual
forces (rov_hil.diagnose.terms): regressed on the quantities the changeable effects act
through (the relays' levels, the velocities, the attitude), they follow one law before a time
and another after. detect_change scans the flight for that time (a Chow test per DOF, summed);
when it stands out, each changeable effect is fitted as a ChangedCandidate (its parameters
before and after that time, each segment replayed with the vehicle in force at its middle)
beside the library, and named by the same rules (phases.phase_library).

The vehicle file keeps the later value (the vehicle as it now is), with a note of the change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rov_hil.diagnose.candidates import Candidate
from rov_hil.diagnose.logcheck import clock_words
from rov_hil.diagnose.terms import ResidualForces
from rov_hil.model.force_terms import TERM_INDEX
from rov_hil.model.vehicle import Vehicle

# Effects whose change during a flight the workflow looks for: the physical ones of a few
# parameters (a gyro bias is the sensor's, replayed per variant, not per segment; the damping
# and added-mass scales have too many parameters to fit twice on one flight's segments).
CHANGEABLE = ("current", "buoyancy_offset", "cb_offset", "reverse_thrust_ratio", "thruster_lag", "thruster_gain",
              "tether_drag")
BEFORE = "_before"  # a parameter's value before the change: name + BEFORE
# What the changeable effects act through: the residual force's regressors of the scan
# (and, for a thruster's lag, ResidualForces.lag_probe).
SIGNATURE = ("constant", "relay_port", "relay_starboard", "relay_vertical", "on_port", "on_starboard", "on_vertical",
             "u_m_s", "v_m_s", "w_m_s", "sin_roll", "sin_pitch")
# The scan's evidence a change must show: flights without one reached 1015 at most (45
# flights: each library effect and none at 120, 240 and 360 s, and the three families outside
# the library; the highest a compass that reads off while a thruster runs); a thruster gain
# going from 1.0 to 0.6 at minute 2 of 4, 17,500, the vertical one's to 0.64 (a thruster the
# flight runs a quarter of the time), 1,604; a thruster lag from none to 0.2 s - 0.65 s,
# 31,000 - 41,000. A false alarm costs little: 4 s of flight left out (phases.phase_change),
# and the changed fits compete by the naming rules like any other.
CHANGE_EVIDENCE = 1300.0
WINDOW_OVERLAP = 5.0  # 0.5 s windows every 0.1 s: each sample of the force counts five times
EDGE = 0.1  # no change is sought in the flight's first or last tenth


@dataclass(frozen=True)
class ChangedCandidate(Candidate):
    """An effect whose parameters change at change_s: the parameters after it (the effect's
    own names), then before it (name + BEFORE)."""

    inner: Candidate | None = None
    change_s: float = 0.0

    @property
    def key(self) -> str:
        return f"{self.effect}@{self.change_s:.1f}s"

    def split(self, theta) -> tuple[np.ndarray, np.ndarray]:
        theta = np.asarray(theta, dtype=float)
        k = self.inner.k
        return theta[k:], theta[:k]  # before, after

    def vehicle(self, base: Vehicle, theta) -> Vehicle:
        return self.inner.vehicle(base, self.split(theta)[1])

    def change_times(self) -> tuple[float, ...]:
        return (self.change_s,)

    def vehicle_at(self, base: Vehicle, theta, t_s: float) -> Vehicle:
        before, after = self.split(theta)
        return self.inner.vehicle(base, before if t_s < self.change_s else after)


def changed(cand: Candidate, change_s: float) -> ChangedCandidate:
    """`cand` with its parameters free before and after change_s."""
    two = lambda name: tuple(getattr(cand, name)) * 2  # noqa: E731
    params = cand.params + tuple(p + BEFORE for p in cand.params)
    return ChangedCandidate(cand.effect, params, two("start"), two("lo"), two("hi"), two("step"), two("plausible"),
                            cand.to_effect, note=f"changes at {change_s:.1f} s", inner=cand, change_s=change_s)


def detect_change(rf: ResidualForces) -> tuple[float, float] | None:
    """(time, evidence) of the strongest change in how the residual forces follow the
    changeable effects' quantities, when its evidence exceeds CHANGE_EVIDENCE; else None.
    The evidence is the Chow statistic summed over the DOFs (the residual's variance from
    the split fit, so a model that misses something else all flight long gains nothing),
    over the windows' overlap (WINDOW_OVERLAP)."""
    X = rf.theta[:, [TERM_INDEX[c] for c in SIGNATURE if rf.usable[TERM_INDEX[c]]]]
    designs = [X]
    if len(rf.lag_probe) == len(X):
        # A lag's change is scanned for with the lag probes beside the signature; the
        # signature alone keeps its own evidence (the probes take up part of a gain's change).
        designs.append(np.hstack([X, rf.lag_probe[:, rf.lag_probe.std(axis=0) > 1e-9]]))
    found = [f for f in (_scan(rf, D) for D in designs) if f is not None]
    if not found:
        return None
    best = max(found, key=lambda f: f[1])
    return best if best[1] >= CHANGE_EVIDENCE else None


def _scan(rf: ResidualForces, X: np.ndarray) -> tuple[float, float] | None:
    """(time, evidence) of the strongest split of the residual forces' law over X."""
    p = X.shape[1]
    t = rf.t_s
    if len(t) < 20 * max(p, 1):
        return None

    def scan(grid: np.ndarray) -> np.ndarray:
        out = np.zeros(len(grid))
        for dof in rf.dofs:
            y = rf.force[dof]
            whole = _sse(X, y)
            for i, tau in enumerate(grid):
                before = t < tau
                if before.sum() < 4 * p or (~before).sum() < 4 * p:
                    continue
                split = _sse(X[before], y[before]) + _sse(X[~before], y[~before])
                out[i] += (whole - split) / (split / (len(y) - 2 * p)) / WINDOW_OVERLAP
        return out

    coarse = np.quantile(t, np.linspace(EDGE, 1.0 - EDGE, 41))
    stat = scan(coarse)
    i = int(np.argmax(stat))
    fine = np.linspace(coarse[max(i - 1, 0)], coarse[min(i + 1, len(coarse) - 1)], 21)
    fstat = scan(fine)
    j = int(np.argmax(fstat))
    return float(fine[j]), float(fstat[j])


def _sse(X: np.ndarray, y: np.ndarray) -> float:
    coef = np.linalg.lstsq(X, y, rcond=None)[0]
    r = y - X @ coef
    return float(r @ r)


@dataclass(frozen=True)
class ChangePoint:
    """An effect that changed during the flight: when, and its parameters before and after."""

    effect: str
    at_s: float  # the vehicle clock
    since_start_s: float  # from the flight's first record (what "3:00" counts)
    before: dict[str, float]
    after: dict[str, float]
    changed: tuple[str, ...]  # the parameters that moved by more than their resolution

    def words(self) -> str:
        """'thruster_gain.port 1.00 -> 0.60 at 3:00'."""
        moves = ", ".join(f"{self.effect}.{p} {self.before[p]:.3g} -> {self.after[p]:.3g}" for p in self.changed)
        return f"{moves} at {clock_words(self.since_start_s)}"

    def as_json(self) -> dict:
        return {"effect": self.effect, "at_s": round(self.at_s, 2), "since_start_s": round(self.since_start_s, 2),
                "at": clock_words(self.since_start_s), "before": self.before, "after": self.after,
                "changed": list(self.changed), "words": self.words()}


def change_point(cand: ChangedCandidate, theta, t_first_s: float) -> ChangePoint:
    """The change a fitted ChangedCandidate describes, in the effect's parameter names."""
    before, after = cand.split(theta)
    res = cand.inner.resolution
    names = cand.inner.params
    moved = tuple(p for p, a, b, r in zip(names, before, after, res) if abs(a - b) > r)
    return ChangePoint(cand.effect, cand.change_s, cand.change_s - t_first_s,
                       {p: round(float(v), 6) for p, v in zip(names, before)},
                       {p: round(float(v), 6) for p, v in zip(names, after)}, moved)


def is_changed(cand: Candidate) -> bool:
    return isinstance(cand, ChangedCandidate)


__all__ = ["BEFORE", "CHANGEABLE", "ChangePoint", "ChangedCandidate", "change_point", "changed", "detect_change",
           "is_changed"]
