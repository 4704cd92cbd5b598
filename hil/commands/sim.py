"""`hil sim`: fly a scripted relay programme, or replay a recorded flight, headless."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.errors import UserError
from hil.model import VehicleFileError, load_vehicle
from hil.model.programmes import PROGRAMME_NAMES, programme
from hil.sim.sensors import SensorNoise


def register(sub) -> None:
    p = sub.add_parser("sim", help="fly a scripted relay programme (or replay a flight) headless",
                       description="Fly the 6-DOF model headless and write what the vehicle would report.")
    p.add_argument("--programme", default="mixed", help=f"one of {', '.join(PROGRAMME_NAMES)} (default mixed)")
    p.add_argument("--manoeuvre", default=None, metavar="NAME",
                   help="fly a named manoeuvre and print its metrics (see --list-manoeuvres)")
    p.add_argument("--list-manoeuvres", action="store_true", help="list the named manoeuvres and exit")
    p.add_argument("--current", type=float, nargs=2, default=(0.0, 0.0), metavar=("NORTH", "EAST"),
                   help="constant water current [m/s] for a manoeuvre (default none)")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG", help="with --manoeuvre survey: planned vs flown track")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds to fly (default: one pass of the programme, or the whole replayed flight)")
    p.add_argument("--vehicle", type=Path, default=None, metavar="FILE", help="vehicle file (default AMC ROV-IV)")
    p.add_argument("--inputs", type=Path, default=None, metavar="FLIGHT.tlog",
                   help="replay the thruster states of a recorded flight from its first measured state")
    p.add_argument("--out", type=Path, default=None, metavar="FLIGHT.tlog", help=".tlog (or .csv for the true state)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and the pseudo-random programme")
    p.add_argument("--no-noise", action="store_true", help="ideal sensors")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except (UserError, VehicleFileError, ValueError, FileNotFoundError) as exc:
        print(f"hil sim: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from hil.link.flightlog import read_flight
    from hil.sim.simflight import fly_programme, replay

    if args.list_manoeuvres:
        from hil.sim.manoeuvres import MANOEUVRES

        for name, text in MANOEUVRES.items():
            print(f"{name:15s} {text}")
        return 0
    vehicle = load_vehicle(args.vehicle)
    if args.manoeuvre is not None:
        return _manoeuvre(args, vehicle)
    if args.out is None:
        raise UserError("--out FLIGHT.tlog is required (or .csv)")
    if args.out.suffix.lower() not in (".tlog", ".csv"):
        raise UserError(f"--out must end in .tlog or .csv, got {args.out}")
    if args.duration is not None and args.duration <= 0:
        raise UserError("--duration must be positive")
    noise = SensorNoise.ideal() if args.no_noise else None
    if args.inputs is not None:
        flight = read_flight(args.inputs)
        for note in flight.problems():
            print(f"hil sim: {args.inputs}: {note}", file=sys.stderr)
        count = replay(vehicle, flight, args.out, seed=args.seed, noise=noise)
        print(f"replayed {flight.duration_s:.1f} s of {args.inputs} through {vehicle.name}: {count} records -> {args.out}")
        return 0
    prog = programme(args.programme, seed=args.seed)
    duration = args.duration if args.duration is not None else prog.period_s
    count = fly_programme(vehicle, prog, duration, args.out, seed=args.seed, noise=noise)
    print(f"flew '{prog.name}' ({prog.description}) for {duration:.1f} s: {count} records -> {args.out}")
    return 0


def _manoeuvre(args: argparse.Namespace, vehicle) -> int:
    from hil.sim.manoeuvres import fly_manoeuvre, plot_survey

    if args.out is not None and args.out.suffix.lower() not in (".tlog", ".csv"):
        raise UserError(f"--out must end in .tlog or .csv, got {args.out}")
    noise = SensorNoise.ideal() if args.no_noise else None
    result = fly_manoeuvre(args.manoeuvre, vehicle, out=args.out, seed=args.seed, noise=noise,
                           current_north_m_s=args.current[0], current_east_m_s=args.current[1])
    print(f"{result.name}: {result.description}")
    for metric in result.metrics:
        print(metric.line())
    for note in result.notes:
        print(f"note: {note}")
    if args.plot is not None:
        if result.planned is None:
            raise UserError("--plot draws a planned track: use it with --manoeuvre survey")
        plot_survey(result, args.plot)
        print(f"plot -> {args.plot}")
    if args.out is not None:
        print(f"flight -> {args.out}")
    return 0
