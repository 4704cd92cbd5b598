"""`hil sim`: fly a scripted relay programme, or replay a recorded flight, headless."""

from __future__ import annotations

import argparse
import sys

from rov_hil.cli.paths import InputFile, Name, Number, OutputFile, os_errors, require_flight_log
from rov_hil.errors import UserError
from rov_hil.model import VehicleFileError, load_vehicle
from rov_hil.model.programmes import PROGRAMME_NAMES, programme
from rov_hil.sim.sensors import SensorNoise


def register(sub) -> None:
    from rov_hil.sim.manoeuvres import MANOEUVRES

    p = sub.add_parser("sim", help="fly a scripted relay programme (or replay a flight) headless",
                       description="Fly the 6-DOF model headless and write what the vehicle would report.")
    p.add_argument("--programme", default=None, type=Name("programme", PROGRAMME_NAMES), metavar="NAME",
                   help=f"one of {', '.join(PROGRAMME_NAMES)} (default mixed)")
    p.add_argument("--manoeuvre", default=None, metavar="NAME", type=Name("manoeuvre", MANOEUVRES),
                   help="fly a named manoeuvre and print its metrics (see --list-manoeuvres)")
    p.add_argument("--list-manoeuvres", action="store_true", help="list the named manoeuvres and exit")
    p.add_argument("--current", type=float, nargs=2, default=None, metavar=("NORTH", "EAST"),
                   help="with --manoeuvre: constant water current [m/s] (default none)")
    p.add_argument("--plot", type=OutputFile("plot", (".png",), option="--plot"), default=None, metavar="PNG",
                   help="with --manoeuvre survey: planned vs flown track")
    p.add_argument("--duration", type=Number(float, above=0, unit="s"), default=None, metavar="S",
                   help="seconds to fly (default: one pass of the programme, or the whole replayed flight); "
                        "a manoeuvre has its own length")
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
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and the pseudo-random programme")
    p.add_argument("--no-noise", action="store_true", help="ideal sensors")
    p.set_defaults(func=run)


def _refuse_options_of_other_modes(args: argparse.Namespace) -> None:
    """An option that does not apply to the chosen mode is refused, never silently ignored."""
    if args.manoeuvre is not None:
        for given, name in ((args.duration is not None, "--duration"), (args.inputs is not None, "--inputs"),
                            (args.programme is not None, "--programme")):
            if given:
                raise UserError(f"{name} does not apply to --manoeuvre (a manoeuvre has its own length and inputs)")
        if args.plot is not None and args.manoeuvre != "survey":
            raise UserError(f"--plot draws the planned track of --manoeuvre survey, not of {args.manoeuvre}")
        return
    for given, name in ((args.plot is not None, "--plot"), (args.current is not None, "--current"),
                        (args.params is not None, "--params")):
        if given:
            raise UserError(f"{name} applies to --manoeuvre only (see hil sim --list-manoeuvres)")
    if args.inputs is not None and args.programme is not None:
        raise UserError("--programme does not apply to --inputs (the recorded flight's thruster states are flown)")


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except (UserError, VehicleFileError, ValueError, FileNotFoundError) as exc:
        print(f"hil sim: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from rov_hil.link.flightlog import read_flight, relay_mismatch
    from rov_hil.sim.simflight import fly_programme, replay

    if args.list_manoeuvres:
        from rov_hil.sim.manoeuvres import MANOEUVRES

        for name, text in MANOEUVRES.items():
            print(f"{name:15s} {text}")
        return 0
    params = None
    if args.params is not None:
        from rov_hil.tune.paramfile import read_params

        params = read_params(args.params)  # a file that is no parameter file says so first
    _refuse_options_of_other_modes(args)
    vehicle = load_vehicle(args.vehicle)
    if args.manoeuvre is not None:
        return _manoeuvre(args, vehicle, params)
    if args.out is None:
        raise UserError("--out FLIGHT.tlog is required (or .csv)")
    noise = SensorNoise.ideal() if args.no_noise else None
    what = "rows" if args.out.suffix.lower() == ".csv" else "records"
    if args.inputs is not None:
        require_flight_log(args.inputs)
        flight = read_flight(args.inputs)  # every problem with the log is found before --out is made
        why = relay_mismatch(flight, len(vehicle.thrusters))
        if why is not None:
            raise UserError(f"--inputs {args.inputs}: {why}: its outputs cannot be flown as {vehicle.name}'s relays")
        for note in flight.problems():
            print(f"hil sim: {args.inputs}: {note}", file=sys.stderr)
        with os_errors(args.out, "writing --out"):
            count = replay(vehicle, flight, args.out, seed=args.seed, noise=noise)
        print(
            f"replayed {flight.duration_s:.1f} s of {args.inputs} through {vehicle.name}: {count} {what} -> {args.out}"
        )
        return 0
    prog = programme(args.programme or "mixed", seed=args.seed)
    duration = args.duration if args.duration is not None else prog.period_s
    with os_errors(args.out, "writing --out"):
        count = fly_programme(vehicle, prog, duration, args.out, seed=args.seed, noise=noise)
    print(f"flew '{prog.name}' ({prog.description}) for {duration:.1f} s: {count} {what} -> {args.out}")
    return 0


def _manoeuvre(args: argparse.Namespace, vehicle, params: dict[str, float] | None) -> int:
    from rov_hil.sim.manoeuvres import fly_manoeuvre, plot_survey

    noise = SensorNoise.ideal() if args.no_noise else None
    current = args.current or (0.0, 0.0)
    autopilot, cycle = None, None
    if params is not None:
        from rov_hil.tune.space import check_values, flight_settings

        check_values(params, vehicle, source=str(args.params))
        autopilot, cycle = flight_settings(params, vehicle)
    with os_errors(args.out, "writing --out"):
        result = fly_manoeuvre(
            args.manoeuvre,
            vehicle,
            out=args.out,
            seed=args.seed,
            noise=noise,
            current_north_m_s=current[0],
            current_east_m_s=current[1],
            autopilot_params=autopilot,
            relay_cycle_s=cycle,
        )
    print(f"{result.name}: {result.description}")
    for metric in result.metrics:
        print(metric.line())
    for note in result.notes:
        print(f"note: {note}")
    if args.plot is not None:
        with os_errors(args.plot, "writing --plot"):
            plot_survey(result, args.plot)
        print(f"plot -> {args.plot}")
    if args.out is not None:
        print(f"flight -> {args.out}")
    return 0
