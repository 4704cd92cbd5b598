"""`hil mission`: write, check and upload waypoint missions (local NED, metres)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.options import BAUD_RATES, InputFile, Number, OutputFile
from rov_hil.cli.paths import os_errors
from rov_hil.control.mission import (
    LAWNMOWER_BOUNDS,
    WAYPOINT_BOUNDS,
    check_mission,
    dump_mission,
    lawnmower,
    load_mission,
)
from rov_hil.files import write_atomic


@dataclass(frozen=True)
class UploadConfig:
    file: Path
    port: str | None = None
    connect: str | None = None
    baud: int = 115200
    signing_key: Path | None = None
    connect_timeout_s: float = 5.0


@dataclass(frozen=True)
class ShowConfig:
    file: Path


@dataclass(frozen=True)
class LawnmowerConfig:
    out: Path
    force: bool = False
    lanes: int = 4
    lane_length_m: float = 10.0
    spacing_m: float = 2.0
    depth_m: float = 1.5
    speed_m_s: float = 0.45
    heading_deg: float = 0.0
    origin_m: tuple[float, float] = (0.0, 0.0)


UPLOAD_RULES = (
    Rule("baud", "--baud applies to a serial --port; a network link (--connect) has none", not_with=("connect",)),
)


def _bounded(key: str, kind=float, unit: str = "") -> Number:
    """The argument type of a lawnmower parameter: the range a mission file allows."""
    lo, hi = LAWNMOWER_BOUNDS[key]
    return Number(kind, at_least=lo, at_most=hi, unit=unit)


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
    up.add_argument("--baud", type=Number(int, at_least=BAUD_RATES[0], at_most=BAUD_RATES[1]), default=115200)
    up.add_argument("--signing-key", type=InputFile("signing key"), default=None, metavar="FILE",
                    help="key file of `hil keygen` (signed link)")
    up.add_argument("--connect-timeout", dest="connect_timeout_s", type=Number(float, above=0, at_most=600, unit="s"),
                    default=5.0, metavar="S")
    declare(up, UploadConfig, _upload, UPLOAD_RULES)
    show = msub.add_parser("show", help="check a mission file and list its waypoints")
    show.add_argument("file", type=InputFile("mission", (".toml",)), metavar="MISSION.toml")
    declare(show, ShowConfig, _show)
    mow = msub.add_parser("lawnmower", help="write a lawnmower survey mission file")
    mow.add_argument("--out", type=OutputFile("mission", (".toml",), option="--out"), required=True,
                     metavar="MISSION.toml")
    mow.add_argument("--force", action="store_true", help="replace an existing --out file")
    mow.add_argument("--lanes", type=_bounded("lanes", int), default=4)
    mow.add_argument("--lane-length", dest="lane_length_m", type=_bounded("lane_length_m", unit="m"), default=10.0,
                     metavar="M")
    mow.add_argument("--spacing", dest="spacing_m", type=_bounded("lane_spacing_m", unit="m"), default=2.0,
                     metavar="M")
    mow.add_argument("--depth", dest="depth_m", type=_bounded("depth_m", unit="m"), default=1.5, metavar="M")
    mow.add_argument("--speed", dest="speed_m_s", type=_bounded("speed_m_s", unit="m/s"), default=0.45,
                     metavar="M/S")
    mow.add_argument("--heading", dest="heading_deg", type=_bounded("heading_deg", unit="deg"), default=0.0,
                     metavar="DEG", help="direction of the first lane")
    lo, hi = WAYPOINT_BOUNDS["north_m"]
    mow.add_argument("--origin", dest="origin_m", type=Number(float, at_least=lo, at_most=hi, unit="m"), nargs=2,
                     default=(0.0, 0.0), metavar=("NORTH", "EAST"))
    declare(mow, LawnmowerConfig, _lawnmower)


def _show(config: ShowConfig) -> int:
    m = load_mission(config.file)
    print(f"{m.name}: {len(m.waypoints)} waypoints, {m.length_m:.1f} m")
    for i, w in enumerate(m.waypoints):
        print(f"{i:3d}  N {w.north_m:8.2f}  E {w.east_m:8.2f}  depth {w.depth_m:5.2f} m  "
              f"{w.speed_m_s:.2f} m/s  radius {w.acceptance_radius_m:.2f} m")
    return 0


def _lawnmower(config: LawnmowerConfig) -> int:
    # Each parameter is in its range (argparse, rov_hil.cli.options.Number); the mission made of
    # them is checked as `hil mission show` checks a file, so what is written can be flown.
    m = lawnmower(config.origin_m, config.lane_length_m, config.spacing_m, config.lanes, config.depth_m,
                  config.speed_m_s, config.heading_deg)
    check_mission(m, f"--out {config.out}")
    with os_errors(config.out, "writing --out"):
        write_atomic(config.out, dump_mission(m))
    print(f"{len(m.waypoints)} waypoints, {m.length_m:.1f} m -> {config.out}")
    return 0


def _upload(config: UploadConfig) -> int:
    from rov_hil.link.mission_protocol import upload_mission
    from rov_hil.link.network import parse_endpoint
    from rov_hil.link.signing import load_key_file
    from rov_hil.link.vehicle_link import VehicleLink

    mission = load_mission(config.file)
    key = load_key_file(config.signing_key) if config.signing_key else None
    if config.connect:
        link = VehicleLink.connect(parse_endpoint(config.connect), signing_key=key, reconnect=False)
    else:
        link = VehicleLink.open(config.port, config.baud, signing_key=key)
    with link:
        link.wait_heartbeat(config.connect_timeout_s)
        count = upload_mission(link, mission)
    print(f"uploaded {len(mission.waypoints)} waypoints ({count} items) from {config.file}; fly it in AUTO")
    return 0
