"""`hil mission`: write, check and upload waypoint missions (local NED, metres)."""

from __future__ import annotations

import argparse
import sys

from rov_hil.cli.paths import InputFile, Number, OutputFile, os_errors
from rov_hil.control.mission import MissionFileError, dump_mission, lawnmower, load_mission
from rov_hil.errors import UserError
from rov_hil.identify.datafiles import atomic_write


def register(sub) -> None:
    p = sub.add_parser("mission", help="write, check and upload waypoint missions",
                       description="Missions are TOML files of [[waypoint]] tables (north_m, east_m, depth_m, "
                                   "speed_m_s, acceptance_radius_m) in a local NED frame.")
    msub = p.add_subparsers(dest="mission_command", metavar="ACTION", required=True)
    up = msub.add_parser("upload", help="upload a mission file to the vehicle by the MAVLink mission protocol")
    up.add_argument("file", type=InputFile("mission", (".toml",)), metavar="MISSION.toml")
    where = up.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", metavar="DEVICE", help="serial device of the board")
    where.add_argument("--connect", metavar="URL",
                       help="a network link: udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT (as hil run)")
    up.add_argument("--baud", type=Number(int, above=0), default=115200)
    up.add_argument("--signing-key", type=InputFile("signing key"), default=None, metavar="FILE",
                    help="key file of `hil keygen` (signed link)")
    up.add_argument("--connect-timeout", type=Number(float, above=0, unit="s"), default=5.0, metavar="S")
    up.set_defaults(func=_upload)
    show = msub.add_parser("show", help="check a mission file and list its waypoints")
    show.add_argument("file", type=InputFile("mission", (".toml",)), metavar="MISSION.toml")
    show.set_defaults(func=_show)
    mow = msub.add_parser("lawnmower", help="write a lawnmower survey mission file")
    mow.add_argument("--out", type=OutputFile("mission", (".toml",), option="--out"), required=True,
                     metavar="MISSION.toml")
    mow.add_argument("--force", action="store_true", help="replace an existing --out file")
    mow.add_argument("--lanes", type=Number(int, at_least=1), default=4)
    mow.add_argument("--lane-length", type=Number(float, above=0, unit="m"), default=10.0, metavar="M")
    mow.add_argument("--spacing", type=Number(float, above=0, unit="m"), default=2.0, metavar="M")
    mow.add_argument("--depth", type=Number(float, at_least=0, unit="m"), default=1.5, metavar="M")
    mow.add_argument("--speed", type=Number(float, above=0, at_most=2, unit="m/s"), default=0.45, metavar="M/S")
    mow.add_argument("--heading", type=float, default=0.0, metavar="DEG", help="direction of the first lane")
    mow.add_argument("--origin", type=float, nargs=2, default=(0.0, 0.0), metavar=("NORTH", "EAST"))
    mow.set_defaults(func=_lawnmower)


def _fail(exc: Exception) -> int:
    print(f"hil mission: {exc}", file=sys.stderr)
    return 2


def _show(args: argparse.Namespace) -> int:
    try:
        m = load_mission(args.file)
    except MissionFileError as exc:
        return _fail(exc)
    print(f"{m.name}: {len(m.waypoints)} waypoints, {m.length_m:.1f} m")
    for i, w in enumerate(m.waypoints):
        print(f"{i:3d}  N {w.north_m:8.2f}  E {w.east_m:8.2f}  depth {w.depth_m:5.2f} m  "
              f"{w.speed_m_s:.2f} m/s  radius {w.acceptance_radius_m:.2f} m")
    return 0


def _lawnmower(args: argparse.Namespace) -> int:
    # The bounds of --lanes, --lane-length, --spacing, --depth and --speed are checked by argparse
    # (rov_hil.cli.paths.Number), each error naming its option.
    m = lawnmower(tuple(args.origin), args.lane_length, args.spacing, args.lanes, args.depth, args.speed, args.heading)
    try:
        with os_errors(args.out, "writing --out"):
            atomic_write(args.out, dump_mission(m).encode("utf-8"))
    except UserError as exc:
        return _fail(exc)
    print(f"{len(m.waypoints)} waypoints, {m.length_m:.1f} m -> {args.out}")
    return 0


def _upload(args: argparse.Namespace) -> int:
    from rov_hil.link.mission_protocol import upload_mission
    from rov_hil.link.network import parse_endpoint
    from rov_hil.link.signing import load_key_file
    from rov_hil.link.vehicle_link import VehicleLink

    try:
        mission = load_mission(args.file)
        key = load_key_file(args.signing_key) if args.signing_key else None
        if args.connect and args.baud != 115200:
            raise UserError("--baud applies to a serial --port; a network link (--connect) has none")
        if args.connect:
            link = VehicleLink.connect(parse_endpoint(args.connect), signing_key=key, reconnect=False)
        else:
            link = VehicleLink.open(args.port, args.baud, signing_key=key)
        with link:
            link.wait_heartbeat(args.connect_timeout)
            count = upload_mission(link, mission)
    except (MissionFileError, UserError) as exc:
        return _fail(exc)
    print(f"uploaded {len(mission.waypoints)} waypoints ({count} items) from {args.file}; fly it in AUTO")
    return 0
