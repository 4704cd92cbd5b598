"""`hil replay FLIGHT.tlog [--out X.rrd] [--console]`: a recorded flight as a 3D recording.

Writes the Rerun recording of any .tlog (beside it by default), the same entities a live
run records; --console also plays the flight through the pilot console (read-only), and
--rerun-spawn opens the Rerun viewer on it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.errors import UserError


def register(sub) -> None:
    p = sub.add_parser("replay", help="turn a recorded flight (.tlog) into a 3D recording (.rrd), or play it",
                       description="Write the Rerun recording (.rrd) of a recorded flight; optionally play it "
                                   "through the pilot console.")
    p.add_argument("tlog", type=Path, metavar="FLIGHT.tlog", help="flight log to replay")
    p.add_argument("--out", type=Path, default=None, metavar="X.rrd", help="where to write (default: beside the .tlog)")
    p.add_argument("--console", action="store_true", help="also play the flight through the console (read-only)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X", help="console playback speed (default 1)")
    p.add_argument("--rerun-spawn", action="store_true", help="open the Rerun viewer on the recording")
    p.add_argument("--vehicle", type=Path, default=None, metavar="FILE",
                   help="vehicle file for the box and thrusters (default AMC ROV-IV)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except (UserError, ValueError, FileNotFoundError, OSError) as exc:
        print(f"hil replay: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from hil.link.mavlink_io import TlogDamage
    from hil.model import VehicleFileError, load_vehicle

    from groundstation.replay import play_in_console, tlog_to_rrd

    if not args.tlog.is_file():
        raise UserError(f"{args.tlog}: no such flight log")
    if args.out is not None and args.out.suffix.lower() != ".rrd":
        raise UserError(f"--out must end in .rrd, got {args.out}")
    if args.speed <= 0:
        raise UserError("--speed must be positive")
    try:
        vehicle = load_vehicle(args.vehicle)
    except VehicleFileError as exc:
        raise UserError(str(exc)) from None
    damage = TlogDamage()
    out, frames, poses = tlog_to_rrd(args.tlog, args.out, vehicle=vehicle, spawn=args.rerun_spawn, damage=damage)
    if not damage.clean:
        print(f"hil replay: {args.tlog}: {damage.summary()}; replayed up to the damage", file=sys.stderr)
    if poses == 0:
        print(f"hil replay: {args.tlog}: no ATTITUDE messages: the recording has no vehicle pose", file=sys.stderr)
    print(f"{args.tlog}: {frames} messages, {poses} poses -> {out}")
    if args.console:
        if not sys.stdout.isatty():
            raise UserError("--console needs a terminal")
        return play_in_console(args.tlog, speed=args.speed, vehicle=vehicle)
    return 0
