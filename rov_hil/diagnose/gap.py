"""The gap between model and flight: per-channel RMSE and one normalised total.

Each channel's RMSE is divided by that channel's sensor noise (estimated from the flight), so
the total is in units of noise: about 1 when the model explains the flight down to the
sensors, and N when the model misses by N times what the sensors can resolve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rov_hil.diagnose.data import CHANNELS, FlightData


@dataclass(frozen=True)
class Gap:
    """Held-out RMSE per channel (its own unit), the same over noise, and the total."""

    rmse: dict[str, float]
    normalised: dict[str, float]
    total: float

    def as_json(self) -> dict:
        out: dict = {c: round(v, 6) for c, v in self.rmse.items()}
        out["total"] = round(self.total, 4)
        return out


def gap_of(stats: dict[str, tuple[float, float, int]], data: FlightData) -> Gap:
    """Gap from per-channel (mse, kappa, n) statistics of a replay."""
    rmse = {c: float(np.sqrt(s[0])) for c, s in stats.items() if s[2] > 0}
    norm = {c: v / data.channels[c].noise for c, v in rmse.items()}
    total = float(np.sqrt(np.mean([z * z for z in norm.values()]))) if norm else float("nan")
    return Gap(rmse, norm, total)


def total_of(stats: dict[str, tuple[float, float, int]], data: FlightData) -> float:
    return gap_of(stats, data).total


def unit_of(channel: str) -> str:
    return CHANNELS[channel][1]


def channels_made_worse(before: Gap, after: Gap, tolerance: float = 0.05) -> list[str]:
    """Channels whose held-out RMSE grew by more than `tolerance`, counting a channel at the
    noise floor as no worse while it stays within the tolerance of the floor (RMSE at the
    floor moves with the start corrections' fit, not with the model)."""
    return [c for c, b in before.normalised.items()
            if c in after.normalised and after.normalised[c] > (1.0 + tolerance) * max(b, 1.0)]
