"""`hil sim`: fly a scripted relay programme, a named manoeuvre, or replay a recorded flight, headless."""

from __future__ import annotations

import sys
from dataclasses import dataclass, fields
from pathlib import Path

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.options import DAY_S, InputFile, Name, Number, OutputFile, seed_option
from rov_hil.cli.paths import os_errors, require_flight_log
from rov_hil.errors import UserError
from rov_hil.model import load_vehicle
from rov_hil.model.effects import EFFECT_BOUNDS
from rov_hil.model.programmes import PROGRAMME_NAMES, programme
from rov_hil.sim.sensors import SensorNoise


@dataclass(frozen=True)
class SimConfig:
    programme: str | None = None
    manoeuvre: str | None = None
    list_manoeuvres: bool = False
    current_m_s: tuple[float, float] | None = None  # north, east
    plot: Path | None = None
    duration_s: float | None = None
    vehicle: Path | None = None
    inputs: Path | None = None
    out: Path | None = None
    force: bool = False
    params: Path | None = None
    seed: int = 0
    no_noise: bool = False


_OWN = "(a manoeuvre has its own length and inputs)"
_MANOEUVRE_ONLY = "applies to --manoeuvre only (see hil sim --list-manoeuvres)"
RULES = (
    Rule("list_manoeuvres", "--list-manoeuvres lists the manoeuvres and exits: no other option applies",
         not_with=tuple(f.name for f in fields(SimConfig) if f.name != "list_manoeuvres")),
    Rule("duration_s", f"--duration does not apply to --manoeuvre {_OWN}", not_with=("manoeuvre",)),
    Rule("inputs", f"--inputs does not apply to --manoeuvre {_OWN}", not_with=("manoeuvre",)),
    Rule("programme", f"--programme does not apply to --manoeuvre {_OWN}", not_with=("manoeuvre",)),
    Rule("plot", f"--plot {_MANOEUVRE_ONLY}", only_with=("manoeuvre",)),
    Rule("plot", "--plot draws the planned track of --manoeuvre survey, not of {manoeuvre}",
         only_with=("manoeuvre=survey",)),
    Rule("current_m_s", f"--current {_MANOEUVRE_ONLY}", only_with=("manoeuvre",)),
    Rule("params", f"--params {_MANOEUVRE_ONLY}", only_with=("manoeuvre",)),
    Rule("programme", "--programme does not apply to --inputs (the recorded flight's thruster states are flown)",
         not_with=("inputs",)),
    Rule("duration_s", "--duration does not apply to --inputs (the replay flies the whole recorded flight)",
         not_with=("inputs",)),
    Rule("seed", "--seed does not apply to --inputs (a replay's sensors are ideal: there is no noise to seed)",
         not_with=("inputs",)),
    Rule("no_noise", "--no-noise does not apply to --inputs (a replay's sensors are ideal already)",
         not_with=("inputs",)),
    Rule("force", "--force replaces an existing --out or --plot: give one", only_with=("out", "plot")),
)


def register(sub) -> None:
    from rov_hil.sim.manoeuvres import MANOEUVRES

    lo, hi = EFFECT_BOUNDS["current"]["north_m_s"]
    p = sub.add_parser("sim", help="fly a scripted relay programme (or replay a flight) headless",
                       description="Fly the 6-DOF model headless and write what the vehicle would report.")
    p.add_argument("--programme", default=None, type=Name("programme", PROGRAMME_NAMES), metavar="NAME",
                   help=f"one of {', '.join(PROGRAMME_NAMES)} (default mixed)")
    p.add_argument("--manoeuvre", default=None, metavar="NAME", type=Name("manoeuvre", MANOEUVRES),
                   help="fly a named manoeuvre and print its metrics (see --list-manoeuvres)")
    p.add_argument("--list-manoeuvres", action="store_true", help="list the named manoeuvres and exit")
    p.add_argument("--current", dest="current_m_s", type=Number(float, at_least=lo, at_most=hi, unit="m/s"), nargs=2,
                   default=None, metavar=("NORTH", "EAST"),
                   help="with --manoeuvre: constant water current [m/s] (default none)")
    p.add_argument("--plot", type=OutputFile("plot", (".png",), option="--plot"), default=None, metavar="PNG",
                   help="with --manoeuvre survey: planned vs flown track")
    p.add_argument("--duration", dest="duration_s", type=Number(float, above=0, at_most=DAY_S, unit="s"),
                   default=None, metavar="S",
                   help="seconds to fly the programme (default: one pass of it); a manoeuvre has its own length, "
                        "a replay the recorded flight's")
    p.add_argument("--vehicle", type=InputFile("vehicle"), default=None, metavar="FILE",
                   help="vehicle file (default AMC ROV-IV)")
    p.add_argument("--inputs", type=InputFile("flight log", (".tlog",)), default=None, metavar="FLIGHT.tlog",
                   help="replay the thruster states of a recorded flight from its first measured state")
    p.add_argument("--out", type=OutputFile("flight log", (".tlog", ".csv"), option="--out"), default=None,
                   metavar="FLIGHT.tlog", help=".tlog (or .csv for the true state)")
    p.add_argument("--force", action="store_true", help="replace an existing --out / --plot file")
    p.add_argument("--params", type=InputFile("parameter file"), default=None, metavar="FILE",
                   help="with --manoeuvre: fly the autopilot with these parameters (a `hil tune` file, "
                        "MAVProxy's NAME VALUE lines)")
    p.add_argument("--seed", default=0, **seed_option("seed of the sensor noise and the pseudo-random programme"))
    p.add_argument("--no-noise", action="store_true", help="ideal sensors")
    declare(p, SimConfig, run, RULES)


def run(config: SimConfig) -> int:
    from rov_hil.link.flightlog import read_flight, relay_mismatch
    from rov_hil.sim.simflight import fly_programme, replay

    if config.list_manoeuvres:
        from rov_hil.sim.manoeuvres import MANOEUVRES

        for name, text in MANOEUVRES.items():
            print(f"{name:15s} {text}")
        return 0
    vehicle = load_vehicle(config.vehicle)
    if config.manoeuvre is not None:
        return _manoeuvre(config, vehicle)
    if config.out is None:
        raise UserError("--out FLIGHT.tlog is required (or .csv)")
    noise = SensorNoise.ideal() if config.no_noise else None
    what = "rows" if config.out.suffix.lower() == ".csv" else "records"
    if config.inputs is not None:
        require_flight_log(config.inputs)
        flight = read_flight(config.inputs)  # every problem with the log is found before --out is made
        why = relay_mismatch(flight, len(vehicle.thrusters))
        if why is not None:
            raise UserError(f"--inputs {config.inputs}: {why}: its outputs cannot be flown as {vehicle.name}'s relays")
        for note in flight.problems():
            print(f"hil sim: {config.inputs}: {note}", file=sys.stderr)
        try:
            with os_errors(config.out, "writing --out"):
                count = replay(vehicle, flight, config.out)
        except ValueError as exc:  # the log lacks what a replay needs (no ATTITUDE, no SERVO_OUTPUT_RAW)
            raise UserError(str(exc)) from None
        print(f"replayed {flight.duration_s:.1f} s of {config.inputs} through {vehicle.name}: {count} {what} "
              f"-> {config.out}")
        return 0
    prog = programme(config.programme or "mixed", seed=config.seed)
    duration = config.duration_s if config.duration_s is not None else prog.period_s
    with os_errors(config.out, "writing --out"):
        count = fly_programme(vehicle, prog, duration, config.out, seed=config.seed, noise=noise)
    print(f"flew '{prog.name}' ({prog.description}) for {duration:.1f} s: {count} {what} -> {config.out}")
    return 0


def _manoeuvre(config: SimConfig, vehicle) -> int:
    from rov_hil.sim.manoeuvres import fly_manoeuvre, plot_survey

    noise = SensorNoise.ideal() if config.no_noise else None
    north, east = config.current_m_s or (0.0, 0.0)
    autopilot, cycle = None, None
    if config.params is not None:
        from rov_hil.tune.paramfile import read_params
        from rov_hil.tune.space import check_values, flight_settings

        params = read_params(config.params)
        check_values(params, vehicle, source=str(config.params))
        autopilot, cycle = flight_settings(params, vehicle)
    with os_errors(config.out, "writing --out"):
        result = fly_manoeuvre(config.manoeuvre, vehicle, out=config.out, seed=config.seed, noise=noise,
                               current_north_m_s=north, current_east_m_s=east, autopilot_params=autopilot,
                               relay_cycle_s=cycle)
    print(f"{result.name}: {result.description}")
    for metric in result.metrics:
        print(metric.line())
    for note in result.notes:
        print(f"note: {note}")
    if config.plot is not None:
        with os_errors(config.plot, "writing --plot"):
            plot_survey(result, config.plot)
        print(f"plot -> {config.plot}")
    if config.out is not None:
        print(f"flight -> {config.out}")
    return 0
