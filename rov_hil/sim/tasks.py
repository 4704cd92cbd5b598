"""The closed-loop tasks: what `hil sim --manoeuvre` flies through the onboard autopilot, and
what a batch of N vehicles flies (rov_hil.sim.batch) with the same set-up and metrics.

A task is the mode, how long, the pilot's sticks, the targets set once the mode is entered,
and how its error is measured (the band for the settling time, the steady window).
"""

from __future__ import annotations

from dataclasses import dataclass

from rov_hil.control.autopilot import PilotInput
from rov_hil.control.mission import Mission, lawnmower


@dataclass(frozen=True)
class Task:
    name: str
    description: str
    mode: str  # the autopilot mode flown
    duration_s: float
    pilot: PilotInput = PilotInput()  # noqa: RUF009 (frozen: one shared default is right)
    depth_target_m: float | None = None  # set once the mode is entered (ALT_HOLD's step)
    heading_target_deg: float | None = None  # ... (STABILIZE's turn)
    band: float = 0.0  # the settling time is the last time the error is outside this
    steady_after_s: float = 0.0  # steady-state figures from this time on


def survey_mission() -> Mission:
    """The survey of the README's table: 4 lanes of 10 m, 2 m apart, at 1.5 m depth, 0.45 m/s,
    from where the vehicle starts (the origin). `hil run --script survey` flies the same."""
    return lawnmower(lanes=4, lane_length_m=10.0, lane_spacing_m=2.0, depth_m=1.5, speed_m_s=0.45)


TASKS: dict[str, Task] = {
    "depth_hold": Task("depth_hold", "depth hold (ALT_HOLD): step from 1 m to 2 m, hold 60 s (closed loop)",
                       "ALT_HOLD", 90.0, depth_target_m=2.0, band=0.05, steady_after_s=30.0),
    "heading_hold": Task("heading_hold",
                         "heading hold (STABILIZE): turn to 90 deg while driving at half demand, hold (closed loop)",
                         "STABILIZE", 60.0, PilotInput(forward=0.5), heading_target_deg=90.0, band=3.0,
                         steady_after_s=20.0),
    "survey": Task("survey", "lawnmower survey (AUTO): 4 lanes of 10 m, 2 m apart, at 1.5 m depth (closed loop)",
                   "AUTO", 240.0),
}

__all__ = ["TASKS", "Task", "survey_mission"]
