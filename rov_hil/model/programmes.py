"""Scripted open-loop relay programmes: relay levels (port, starboard, vertical) over time.

They are the paper's open-loop manoeuvres and identification inputs, flown headless by
`hil sim`. Pure data: a programme is a list of (start time, levels) segments.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

Levels = tuple[int, int, int]


@dataclass(frozen=True)
class Programme:
    name: str
    description: str
    segments: tuple[tuple[float, Levels], ...]  # (start_s, levels), sorted
    period_s: float  # the programme repeats after this

    def levels_at(self, t_s: float) -> Levels:
        """Relay levels commanded at time t_s (the programme repeats)."""
        t = t_s % self.period_s
        current: Levels = (0, 0, 0)
        for start, levels in self.segments:
            if start > t:
                break
            current = levels
        return current


def _sequence(name: str, description: str, steps: list[tuple[float, Levels]]) -> Programme:
    segs, t = [], 0.0
    for duration, levels in steps:
        segs.append((t, levels))
        t += duration
    return Programme(name, description, tuple(segs), t)


def _prbs(seed: int, duration_s: float = 120.0) -> Programme:
    # Horizontal thrusters take random levels with random holds; the vertical thruster
    # alternates down/up pulses of equal length so the vehicle stays in the water column.
    rng = random.Random(seed)
    segs: list[tuple[float, Levels]] = []
    t = 0.0
    vertical_sign = 1
    while t < duration_s:
        hold = rng.uniform(0.5, 3.0)
        port, stbd = rng.choice((-1, 0, 1, 1)), rng.choice((-1, 0, 1, 1))
        vert = 0
        if rng.random() < 0.35:
            vert, vertical_sign = vertical_sign, -vertical_sign
        segs.append((t, (port, stbd, vert)))
        t += hold
    return Programme("prbs", "pseudo-random relay sequence for identification", tuple(segs), t)


def programme(name: str, seed: int = 1) -> Programme:
    """The named programme; ValueError (one line) lists the names when unknown."""
    table = {
        "straight": _sequence("straight", "straight run: both main thrusters forward, then coast",
                              [(20.0, (1, 1, 0)), (10.0, (0, 0, 0))]),
        "turn": _sequence("turn", "turn: port thruster alone (turns to starboard), then coast",
                          [(20.0, (1, 0, 0)), (10.0, (0, 0, 0))]),
        "dive": _sequence("dive", "dive: vertical thruster down, coast, up, coast",
                          [(8.0, (0, 0, 1)), (4.0, (0, 0, 0)), (8.0, (0, 0, -1)), (4.0, (0, 0, 0))]),
        "steps": _sequence("steps", "steps on every degree of freedom, forward and reverse", [
            (10.0, (1, 1, 0)), (5.0, (0, 0, 0)), (10.0, (-1, -1, 0)), (5.0, (0, 0, 0)),
            (6.0, (1, -1, 0)), (4.0, (0, 0, 0)), (6.0, (-1, 1, 0)), (4.0, (0, 0, 0)),
            (5.0, (0, 0, 1)), (4.0, (0, 0, 0)), (5.0, (0, 0, -1)), (4.0, (0, 0, 0)),
        ]),
        "prbs": _prbs(seed),
    }
    mixed_steps = list(table["steps"].segments)
    offset = table["steps"].period_s
    mixed_steps += [(offset + t, lv) for t, lv in table["prbs"].segments]
    table["mixed"] = Programme("mixed", "steps on every axis, then a pseudo-random sequence",
                               tuple(mixed_steps), offset + table["prbs"].period_s)
    if name not in table:
        raise ValueError(f"unknown programme '{name}'; choose one of: {', '.join(sorted(table))}")
    return table[name]


PROGRAMME_NAMES = ("dive", "mixed", "prbs", "steps", "straight", "turn")
