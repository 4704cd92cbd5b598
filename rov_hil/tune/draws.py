"""The conditions a candidate is flown in: currents, sensor-noise seeds, and the diagnosis's
uncertainty.

A draw is one set of conditions: a constant current (speed uniform in [0, current_max],
direction uniform), the seed of the sensor noise, and, with a diagnosis, a value of each
parameter the diagnosis found, uniform within its 95 % interval. The draws are a Latin
hypercube over those dimensions: with a handful of draws each one still covers its own
stratum of current speed and of each interval (independent draws bunch). Every candidate is
flown in the same draws (common random numbers), so two candidates differ by their
parameters, not by their luck.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from rov_hil.errors import UserError
from rov_hil.model import Vehicle


@dataclass(frozen=True)
class Uncertain:
    """A parameter of an effect the diagnosis named, with its 95 % interval."""

    effect: str
    parameter: str
    value: float
    lo: float
    hi: float


@dataclass(frozen=True)
class Draw:
    seed: int
    current_north_m_s: float = 0.0
    current_east_m_s: float = 0.0
    effects: tuple[tuple[str, str, float], ...] = ()  # (effect, parameter, value) drawn

    def vehicle(self, base: Vehicle) -> Vehicle:
        """The vehicle in this draw's model (the current is given to the flight, not here)."""
        if not self.effects:
            return base
        fx = base.effects
        for effect, parameter, value in self.effects:
            fx = fx.with_effect(effect, {parameter: value})
        return dataclasses.replace(base, effects=fx)

    def words(self) -> str:
        speed = math.hypot(self.current_north_m_s, self.current_east_m_s)
        toward = math.degrees(math.atan2(self.current_east_m_s, self.current_north_m_s)) % 360
        out = f"seed {self.seed}, current {speed:.3f} m/s toward {toward:.0f} deg"
        return out + "".join(f", {e}.{p} {v:.4g}" for e, p, v in self.effects)


def read_diagnosis(folder: str | Path) -> list[Uncertain]:
    """The parameters a `hil diagnose` report found, each with its 95 % interval (its
    report.json: the named effect and any further ones; parameters held at the vehicle's
    value or not revealed have no interval and are not drawn)."""
    path = Path(folder) / "report.json"
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{folder}: no report.json (a folder `hil diagnose` wrote)") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise UserError(f"{path}: not a diagnosis report (not JSON)") from None
    if not isinstance(report, dict) or "parameters" not in report or "verdict" not in report:
        raise UserError(f"{path}: not a diagnosis report (no verdict and parameters)")
    found: list[Uncertain] = []
    groups = [(report.get("written_effect"), report.get("parameters") or {})]
    groups += [(f.get("effect"), f.get("parameters") or {}) for f in report.get("further_effects") or []]
    for effect, params in groups:
        if not effect:
            continue
        for name, p in params.items():
            ci = p.get("ci95") if isinstance(p, dict) else None
            if not ci or not p.get("revealed", True) or p.get("held_at_vehicle_value"):
                continue
            lo, hi = float(ci[0]), float(ci[1])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise UserError(f"{path}: {effect}.{name} has no usable 95 % interval ({ci})")
            found.append(Uncertain(effect, name, float(p["value"]), lo, hi))
    return found


def robust_draws(count: int, *, current_max_m_s: float, uncertain: list[Uncertain] = (), seed: int = 0,
                 first_noise_seed: int = 1) -> list[Draw]:
    """`count` draws, a Latin hypercube over current speed, direction and each interval."""
    from scipy.stats import qmc

    dims = 2 + len(uncertain)
    u = qmc.LatinHypercube(d=dims, seed=seed).random(count)
    out = []
    for k, row in enumerate(u):
        speed = current_max_m_s * row[0]
        angle = 2.0 * math.pi * row[1]
        effects = tuple((c.effect, c.parameter, c.lo + (c.hi - c.lo) * float(row[2 + i]))
                        for i, c in enumerate(uncertain))
        out.append(Draw(first_noise_seed + k, speed * math.cos(angle), speed * math.sin(angle), effects))
    return out
