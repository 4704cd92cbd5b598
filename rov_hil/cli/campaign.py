"""`hil campaign`: many flights diagnosed, or a sweep of simulations, as tasks on Dask."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rov_hil.cli.paths import InputFile, Number, OutputFile, flight_log_problem
from rov_hil.errors import UserError


def _engine_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("engine (Dask)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (e.g. tcp://10.0.0.5:8786) instead of a local cluster")
    g.add_argument("--workers", type=Number(int, at_least=1), default=None, metavar="N",
                   help="worker processes of the local cluster (default: one per core)")
    g.add_argument("--resume", action="store_true", help="continue a campaign in --out: skip the tasks already done")


def register(sub) -> None:
    p = sub.add_parser("campaign", help="diagnose many flights, or sweep many simulations, on a Dask cluster",
                       description="Run many diagnoses or simulations as tasks on Dask: a local cluster with "
                                   "one worker process per core by default, or an existing cluster "
                                   "(--scheduler). Results are written as each task finishes.")
    csub = p.add_subparsers(dest="campaign_command", metavar="KIND")
    d = csub.add_parser("diagnose", help="`hil diagnose` on every flight, plus a summary across them",
                        description="Diagnose every flight into DIR/NAME/ (as `hil diagnose` does), and write "
                                    "DIR/summary.parquet and DIR/summary.md (effects across flights, each "
                                    "parameter against flight date with its interval and trend).")
    d.add_argument("flights", type=InputFile("flight log", (".tlog",)), nargs="+", metavar="FLIGHT.tlog")
    # A campaign folder is written into again (--resume, a rerun): the command's own job.
    d.add_argument("--out", type=OutputFile("campaign folder", is_dir=True, replaces=True, option="--out"),
                   required=True, metavar="DIR", help="campaign folder")
    d.add_argument("--vehicle", type=InputFile("vehicle"), default=None, metavar="VEHICLE.toml",
                   help="vehicle file of the nominal model (default AMC ROV-IV)")
    d.add_argument("--segment", type=Number(float, above=0.5, unit="s"), default=None, metavar="S",
                   help="segment length in seconds (default 3)")
    d.add_argument("--no-rrd", action="store_true", help="skip each flight's Rerun recording")
    _engine_args(d)
    d.set_defaults(func=run_diagnose)
    s = csub.add_parser("sweep", help="a manoeuvre or programme flown over a grid or random draws (TOML spec)",
                        description="Fly a manoeuvre or relay programme over a grid or random draws of vehicle "
                                    "coefficients, effects, current, controller parameters and seeds, as "
                                    "batches of thousands of vehicles per task (docs/CAMPAIGNS.md).")
    s.add_argument("spec", type=InputFile("campaign spec", (".toml",)), metavar="SPEC.toml")
    s.add_argument("--out", type=OutputFile("campaign folder", is_dir=True, replaces=True, option="--out"),
                   required=True, metavar="DIR", help="campaign folder")
    s.add_argument("--check", action="store_true", help="validate the spec, say what it would run, and stop")
    _engine_args(s)
    s.set_defaults(func=run_sweep)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _fail(exc: Exception) -> int:
    print(f"hil campaign: {exc}", file=sys.stderr)
    return 2


def run_diagnose(args: argparse.Namespace) -> int:
    from rov_hil.campaign.diagnose import run_diagnose_campaign
    from rov_hil.model import VehicleFileError

    problems = [flight_log_problem(f) for f in args.flights]
    if all(problems):  # one broken flight is recorded and the others go on; none at all is a usage error
        return _fail(
            UserError(problems[0] + ("" if len(problems) == 1 else f" (nor are the other {len(problems) - 1})"))
        )
    try:
        res = run_diagnose_campaign(
            [Path(f) for f in args.flights],
            Path(args.out),
            vehicle=Path(args.vehicle) if args.vehicle else None,
            scheduler=args.scheduler,
            workers=args.workers,
            resume=args.resume,
            rrd=not args.no_rrd,
            segment_s=args.segment,
        )
    except (UserError, VehicleFileError, OSError, ValueError) as exc:
        return _fail(exc)
    verdicts = ", ".join(f"{k} x{v}" for k, v in sorted(res["verdicts"].items(), key=lambda kv: -kv[1])) or "none"
    print(
        f"{res['flights']} flights: {res['diagnosed']} diagnosed, {res['failed']} failed "
        f"({res['run']} run now, {res['wall_s']:.1f} s); effects: {verdicts} -> {args.out}/summary.md"
    )
    return 1 if res["failed"] else 0


def run_sweep(args: argparse.Namespace) -> int:
    from rov_hil.campaign.spec import SpecError, load_spec
    from rov_hil.campaign.sweep import run_sweep_campaign
    from rov_hil.model import VehicleFileError

    try:
        spec = load_spec(args.spec)
        if args.check:
            print(spec.describe())
            return 0
        res = run_sweep_campaign(
            spec, Path(args.out), scheduler=args.scheduler, workers=args.workers, resume=args.resume
        )
    except (SpecError, UserError, VehicleFileError, OSError, ValueError) as exc:
        return _fail(exc)
    rate = res["vehicle_minutes"] / res["wall_s"] if res["wall_s"] > 0 else float("nan")
    print(
        f"{spec.name}: {res['rows']} simulations in {res['tasks']} tasks ({res['failed']} failed), "
        f"{res['vehicle_minutes']:,.0f} vehicle-minutes in {res['wall_s']:.1f} s ({rate:,.1f} per second) "
        f"-> {args.out}/summary.md"
    )
    return 1 if res["failed"] else 0


def main(argv: list[str] | None = None) -> int:
    """`python -m rov_hil.cli.campaign KIND ...`: the same command without the rest of the CLI."""
    parser = argparse.ArgumentParser(prog="hil")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["campaign", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("hil campaign: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
