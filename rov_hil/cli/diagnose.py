"""`hil diagnose`: find where model and flight disagree, name the missing effect, add it."""

from __future__ import annotations

import argparse
import sys

from rov_hil.cli.paths import InputFile, Number, OutputFile, free_name, require_flight_log
from rov_hil.errors import UserError
from rov_hil.model import VehicleFileError, load_vehicle


def register(sub) -> None:
    p = sub.add_parser(
        "diagnose", help="name the effect the model misses in a flight log, and add it to the vehicle file",
        description="Replay a flight's thruster states through the model in short segments, measure the gap "
                    "on held-out segments, localise it, fit every effect of the library, name the one that "
                    "explains the flight (or none, or ambiguous), and write the augmented vehicle file.")
    p.add_argument("flight", type=InputFile("flight log", (".tlog",)), metavar="FLIGHT.tlog",
                   help="the flight log (.tlog)")
    p.add_argument("--vehicle", type=InputFile("vehicle"), default=None, metavar="VEHICLE.toml",
                   help="vehicle file of the nominal model (default AMC ROV-IV)")
    p.add_argument("--out", type=OutputFile("diagnosis folder", is_dir=True, option="--out"), default=None,
                   metavar="DIR", help="output directory (default: FLIGHT-diagnosis next to the log, or the next "
                                       "free name when an earlier diagnosis is there)")
    p.add_argument("--force", action="store_true", help="write into an existing --out folder")
    p.add_argument("--workers", type=Number(int, at_least=1), default=2, metavar="N",
                   help="processes for the fits (default 2)")
    p.add_argument("--segment", type=Number(float, above=0.5, unit="s"), default=None, metavar="S",
                   help="segment length in seconds (default 3)")
    p.add_argument("--no-rrd", action="store_true", help="skip the Rerun recording")
    p.add_argument("--system", type=Number(int, at_least=1, at_most=255), default=None, metavar="N",
                   help="the vehicle's MAVLink system id, where the log holds several (default: the autopilot "
                        "with the most ATTITUDE)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except (UserError, VehicleFileError, ValueError, FileNotFoundError, OSError) as exc:
        print(f"hil diagnose: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from rov_hil.diagnose.report import write_report
    from rov_hil.diagnose.workflow import Options, diagnose

    require_flight_log(args.flight)
    if args.workers < 1:
        raise UserError("--workers must be at least 1")
    vehicle = load_vehicle(args.vehicle)
    out = args.out if args.out is not None else free_name(args.flight.with_name(args.flight.stem + "-diagnosis"))
    opts = Options(workers=args.workers) if args.segment is None else Options(workers=args.workers,
                                                                              segment_s=args.segment)
    if opts.segment_s <= 0.5:
        raise UserError("--segment must be longer than 0.5 s")
    from rov_hil.link.flightlog import flight_wear, read_flight

    flight = read_flight(args.flight, system=args.system)  # once: the diagnosis and the wear both read it
    d = diagnose(args.flight, vehicle, opts, flight=flight)
    if flight.pick.others:  # the log holds several vehicles: say which one was diagnosed
        print(f"hil diagnose: {args.flight}: {flight.describe()[-1]}", file=sys.stderr)
    for note in d.data.notes:
        print(f"hil diagnose: {args.flight}: {note}", file=sys.stderr)
    wear = flight_wear(flight, vehicle.relay_budget) if len(flight.servo) >= 2 else None
    js = write_report(d, out, rrd=not args.no_rrd, workers=args.workers, wear=wear)
    params = ", ".join(
        f"{k}={v['value']:.4g}"
        for k, v in js["parameters"].items()
        if v["revealed"] and not v.get("held_at_vehicle_value")
    )
    verdict = d.decision.effect + (f" ({params})" if params else "")
    if d.decision.effect == "ambiguous":
        verdict += f": {' or '.join(d.decision.tied)}"
    for f in js["further_effects"]:
        more = ", ".join(
            f"{k}={v['value']:.4g}"
            for k, v in f["parameters"].items()
            if v["revealed"] and not v.get("held_at_vehicle_value")
        )
        verdict += f" + {f['effect']}" + (f" ({more})" if more else "")
    if d.verdict == "unexplained":
        verdict = f"unexplained ({d.headline})" + (f"; found {verdict}" if d.chosen is not None else "")
    print(
        f"{args.flight}: {verdict}; held-out gap {d.gap_before.total:.2f} -> {d.gap_after.total:.2f} x noise "
        f"[{d.timings_s.get('total_s', 0):.1f} s] -> {out}/report.md"
    )
    return 0
