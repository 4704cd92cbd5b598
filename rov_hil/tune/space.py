"""What `hil tune` searches: each task's parameters, their search ranges, and the table.

The parameters are the vehicle's own (rov_hil.firmware_sim.board_params: the autopilot's gains
and RELAY_CYCLE_S, with their defaults and bounds for this vehicle file), so a tuned value is
one the vehicle accepts. Each task searches the parameters its flight depends on:

- depth_hold (ALT_HOLD): the depth PID and its deadzone (the vertical relay keeps its own
  short cycle, rov_hil.model.simulator.vertical_relays);
- heading_hold (STABILIZE): the timed steering: its band, lead, the gap between corrections,
  the surge's rounding cycle, the angle beyond which it spins on the spot, and the trim for
  a weak thruster (fixed and learnt);
- survey (AUTO): the heading PD on the legs (gains, boundary layer, deadzone), the LOS
  look-ahead, the main pair's relay cycle (AUTO's legs steer through time-proportioning),
  and whether the legs are flown at full thrust or slow into each lane's end, over how far.

No parameter is in two tasks, so `--task all` tunes each task's own parameters on that
task's flights; but the laws are shared (the depth PID holds depth in AUTO too, and the
timed steering takes the survey to its first waypoint), so the tasks are tuned inner law
first: depth hold, heading hold, then the survey with both in place. The search ranges sit
inside the table's bounds; gains and times are searched on a log scale (a factor matters,
not a difference); a switch is off or on. The optimiser works in [0, 1]
per parameter; a point becomes values rounded to three significant figures, and those
rounded values are what is flown and what the file says.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from rov_hil.control.autopilot import PARAMETERS, AutopilotParams
from rov_hil.errors import UserError
from rov_hil.firmware_sim.board_params import param_specs
from rov_hil.firmware_sim.params import ParamSpec, float32
from rov_hil.model import Vehicle

RELAY_CYCLE = "RELAY_CYCLE_S"  # the relay bank's time-proportioning cycle (a board parameter)
FIELD_OF = {pid: name for name, (pid, _, _) in PARAMETERS.items()}  # HDG_KP -> heading_kp
SIGNIFICANT_FIGURES = 3


@dataclass(frozen=True)
class Dimension:
    """One searched parameter: its name on the wire, the range searched, log or linear."""

    name: str
    lo: float
    hi: float
    log: bool = True
    unit: str = ""
    switch: bool = False  # a choice, off (lo) or on (hi): the search tries both from its start

    def value(self, x: float) -> float:
        """The value at x in [0, 1], rounded as it will be flown and written."""
        x = min(1.0, max(0.0, float(x)))
        if self.switch:
            return self.hi if x >= 0.5 else self.lo
        v = self.lo * (self.hi / self.lo) ** x if self.log else self.lo + (self.hi - self.lo) * x
        return round_value(v)

    def is_on(self, value: float) -> bool:
        """A switch's state at value: on in the upper half of its range."""
        return value >= 0.5 * (self.lo + self.hi)

    def other_way(self, value: float) -> float:
        """A switch at value, flipped."""
        return self.lo if self.is_on(value) else self.hi

    def position(self, value: float) -> float:
        """Where value sits in [0, 1] (clipped: a start outside the range starts at its edge)."""
        if self.switch:
            return 0.75 if self.is_on(value) else 0.25  # inside its half, not on the edge
        if self.log:
            x = math.log(max(value, self.lo) / self.lo) / math.log(self.hi / self.lo)
        else:
            x = (value - self.lo) / (self.hi - self.lo)
        return min(1.0, max(0.0, x))


def round_value(v: float) -> float:
    if v == 0 or not math.isfinite(v):
        return v
    return float(float32(round(v, SIGNIFICANT_FIGURES - 1 - math.floor(math.log10(abs(v))))))


TASK_DIMENSIONS: dict[str, tuple[Dimension, ...]] = {
    "depth_hold": (
        Dimension("DEPTH_KP", 0.5, 25.0),
        Dimension("DEPTH_KI", 0.0, 1.5, log=False),
        Dimension("DEPTH_KD", 0.2, 15.0, unit="s"),
        Dimension("DEPTH_DEADZONE", 0.01, 0.3),
    ),
    "heading_hold": (
        Dimension("STEER_BAND_RAD", 0.008, 0.12, unit="rad"),
        Dimension("STEER_LEAD_S", 0.05, 1.2, unit="s"),
        Dimension("STEER_GAP_S", 0.15, 4.0, unit="s"),
        # At most 30 s: at half stick the surge is rounded to full and off in turns of half a
        # cycle; a longer cycle holds heading by hardly driving within the 60 s flight.
        Dimension("STEER_SURGE_CYC", 2.0, 30.0, unit="s"),
        Dimension("STEER_TURN_RAD", 0.15, 1.5, unit="rad"),
        Dimension("STEER_TRIM", -0.5, 0.5, log=False),
        Dimension("STEER_TRIM_KI", 0.0, 2.0, log=False, unit="1/(rad s)"),
        Dimension("STEER_TRIM_KP", 0.0, 4.0, log=False, unit="1/rad"),
    ),
    "survey": (
        Dimension("HDG_KP", 0.8, 16.0),
        Dimension("HDG_KD", 0.03, 3.0, unit="s"),
        Dimension("HDG_BAND_RAD", 0.002, 0.08, unit="rad"),
        Dimension("HDG_DEADZONE", 0.005, 0.2),
        Dimension("LOS_LOOKAHEAD_M", 0.6, 5.0, unit="m"),
        Dimension(RELAY_CYCLE, 0.4, 5.0, unit="s"),
        # Full thrust on the legs (>= 0.5) or slowing into each lane's end: a vehicle whose
        # thrusters lag turns late and overshoots the next lane at full speed.
        Dimension("AUTO_FULL_THR", 0.0, 1.0, log=False, switch=True),
        Dimension("AUTO_SLOW_M", 0.5, 4.0, unit="m"),
    ),
}
TASK_NAMES = tuple(TASK_DIMENSIONS)
TRIM = "STEER_TRIM"
TRIM_KP = "STEER_TRIM_KP"
MODEL_TRIM_KP = 1.0  # the proportional part tried with the model's trim (rov_hil.law.steering)


def model_trim(vehicle: Vehicle) -> float:
    """The timed steering's trim the model asks for: the share of the surge the stronger main
    thruster must be held off for the pair's yaw moments at full thrust to cancel (positive:
    starboard, the port thruster the weaker), from the thrust law's gains and the thrusters'
    yaw arms. 0 for a vehicle whose pair is matched."""
    from rov_hil.model.thrusters import allocation_matrix, thrust_law

    names = [t.name for t in vehicle.thrusters]
    if "port" not in names or "starboard" not in names:
        return 0.0
    yaw_row = allocation_matrix(vehicle)[5]
    gains = thrust_law(vehicle).gains
    port, stbd = (abs(yaw_row[names.index(n)] * gains[names.index(n)]) for n in ("port", "starboard"))
    if max(port, stbd) <= 0:
        return 0.0
    return 1.0 - port / stbd if stbd > port else -(1.0 - stbd / port)


def model_guesses(task: str, vehicle: Vehicle, values: Mapping[str, float]) -> list[dict[str, float]]:
    """Starting points besides the start itself (the search begins from the best of them):
    the start with each of the task's switches the other way (CMA-ES moves by small steps,
    and a step function's other side may never be reached from one side), and for heading
    hold the start with the model's trim when it is not nil, alone and steering by the
    heading error too (STEER_TRIM_KP at MODEL_TRIM_KP)."""
    out = []
    for d in TASK_DIMENSIONS[task]:
        if d.switch:
            out.append({**values, d.name: d.other_way(values.get(d.name, d.lo))})
    if task == "heading_hold":
        trim = round_value(max(-0.5, min(0.5, model_trim(vehicle))))
        if abs(trim) >= 0.02 and values.get(TRIM) != trim:
            out.append({**values, TRIM: trim})
            out.append({**values, TRIM: trim, TRIM_KP: MODEL_TRIM_KP})
    return out
TASK_CHOICES = (*TASK_NAMES, "all")


def tasks_of(choice: str) -> tuple[str, ...]:
    return TASK_NAMES if choice == "all" else (choice,)


def table(vehicle: Vehicle) -> dict[str, ParamSpec]:
    """The vehicle's parameter table (names, defaults for this vehicle file, bounds)."""
    return {s.name: s for s in param_specs(vehicle, 1.0, hil_sensors=False)}


def flyable() -> tuple[str, ...]:
    """The parameters a simulated flight applies: the autopilot's and the relay cycle."""
    return (*FIELD_OF, RELAY_CYCLE)


def defaults(vehicle: Vehicle, names: Sequence[str] | None = None) -> dict[str, float]:
    """The values the vehicle flies with untuned (its table's defaults), float32 as on the wire."""
    t = table(vehicle)
    return {n: float(float32(t[n].default)) for n in (names if names is not None else flyable())}


def check_values(values: Mapping[str, float], vehicle: Vehicle, *, source: str, over_link: bool = False) -> None:
    """A one-line UserError for a name that cannot be applied (a simulated flight applies
    the autopilot's parameters and the relay cycle; over a link, any of the table's) or a
    value outside the table's bounds (what the vehicle would refuse)."""
    t = table(vehicle)
    allowed = tuple(t) if over_link else flyable()
    for name, value in values.items():
        if name not in allowed:
            import difflib

            close = difflib.get_close_matches(name, allowed, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            what = "a parameter of this vehicle" if over_link else "an autopilot parameter a simulated flight applies"
            raise UserError(f"{source}: {name} is not {what}{hint}")
        reason = t[name].check(value)
        if reason is not None:
            raise UserError(f"{source}: {reason}")


def flight_settings(values: Mapping[str, float], vehicle: Vehicle) -> tuple[AutopilotParams, float | None]:
    """The autopilot's parameters and the relay cycle for a simulated flight: the vehicle's
    defaults (sized from its switching budget, as the firmware sizes them) with `values` on top."""
    params = AutopilotParams.for_budget(vehicle.relay_budget)
    fields = {FIELD_OF[n]: float(v) for n, v in values.items() if n in FIELD_OF}
    cycle = values.get(RELAY_CYCLE)
    return dataclasses.replace(params, **fields), (float(cycle) if cycle is not None else None)
