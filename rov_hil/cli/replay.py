"""`hil replay FLIGHT.tlog [--out X.rrd] [--console]`: a recorded flight as a 3D recording.

Writes the Rerun recording of any .tlog (beside it by default), the same entities a live
run records; --console also plays the flight through the pilot console (read-only), and
--rerun-spawn opens the Rerun viewer on it. It says what it read, who sent it and which
sender it took for the vehicle (--system N picks another); a log of a vehicle without
relays (an ArduSub ROV on ESCs) is recorded with its pulse widths and no relay figures.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.options import SPEED_MAX, InputFile, Number, OutputFile
from rov_hil.cli.paths import check_output, free_name, require_flight_log
from rov_hil.errors import UserError


@dataclass(frozen=True)
class ReplayConfig:
    tlog: Path
    out: Path | None = None
    force: bool = False
    console: bool = False
    speed: float | None = None
    rerun_spawn: bool = False
    vehicle: Path | None = None
    system: int | None = None


RULES = (
    Rule("speed", "--speed applies to --console only (the .rrd holds the flight's own timing)", only_with=("console",)),
)


def register(sub) -> None:
    p = sub.add_parser("replay", help="turn a recorded flight (.tlog) into a 3D recording (.rrd), or play it",
                       description="Write the Rerun recording (.rrd) of a recorded flight; optionally play it "
                                   "through the pilot console. The .rrd goes beside the .tlog; when one is "
                                   "already there (the run's own), the replay takes the next free name.")
    p.add_argument("tlog", type=InputFile("flight log", (".tlog",)), metavar="FLIGHT.tlog", help="flight log to replay")
    p.add_argument("--out", type=OutputFile("recording", (".rrd",), option="--out"), default=None, metavar="X.rrd",
                   help="where to write (default: beside the .tlog)")
    p.add_argument("--force", action="store_true", help="replace an existing .rrd")
    p.add_argument("--console", action="store_true", help="also play the flight through the console (read-only)")
    p.add_argument("--speed", type=Number(float, above=0, at_most=SPEED_MAX), default=None, metavar="X",
                   help="with --console: playback speed (default 1)")
    p.add_argument("--rerun-spawn", action="store_true", help="open the Rerun viewer on the recording")
    p.add_argument("--vehicle", type=InputFile("vehicle"), default=None, metavar="FILE",
                   help="vehicle file for the box and thrusters (default AMC ROV-IV)")
    p.add_argument("--system", type=Number(int, at_least=1, at_most=255), default=None, metavar="N",
                   help="the vehicle's MAVLink system id, where the log holds several (default: the autopilot "
                        "with the most ATTITUDE)")
    declare(p, ReplayConfig, run, RULES)


def _output(config: ReplayConfig) -> Path:
    """The .rrd to write: --out (checked by rov_hil.cli.main), else beside the .tlog, at the next free
    name when a recording is already there (unless --force)."""
    from rov_hil.recording import rrd_path_for

    if config.out is not None:
        return config.out
    out = rrd_path_for(config.tlog)
    if out.exists() and not config.force:
        free = free_name(out)
        print(f"hil replay: {out} exists (kept): writing {free}", file=sys.stderr)
        out = free
    return check_output(out, inputs=[config.tlog, config.vehicle], force=config.force)


def _print_wear(tlog: Path, flight, vehicle) -> None:
    """Relay wear of the recorded flight: each physical relay's operations, rate and projected
    life (none for a vehicle without relays)."""
    from rov_hil.link.flightlog import flight_wear

    if len(flight.servo) < 2:
        print(f"hil replay: {tlog}: no SERVO_OUTPUT_RAW: relay wear unknown", file=sys.stderr)
        return
    if flight.other_outputs:
        print(f"{tlog}: no relays on this vehicle: no relay wear")
        return
    for line in flight_wear(flight, vehicle.relay_budget).lines():
        print(line)


def run(config: ReplayConfig) -> int:
    from rov_hil.console.replay import play_in_console, tlog_to_rrd
    from rov_hil.link.flightlog import read_flight
    from rov_hil.model import load_vehicle
    from rov_hil.recording import OtherVehicle

    if config.console and not sys.stdout.isatty():
        raise UserError("--console needs a terminal")
    require_flight_log(config.tlog)
    vehicle = load_vehicle(config.vehicle)
    flight = read_flight(config.tlog, system=config.system)
    v = flight.vehicle
    source = v.key if v is not None else None
    # another kind of vehicle (ESC thrusters, say): recorded with its pulse widths, never as relays
    other = OtherVehicle(v.kind, flight.outputs.channels) if v is not None and flight.other_outputs else None
    if config.console and other is not None:
        raise UserError(f"{config.tlog}: --console shows a relay vehicle's thrusters, and this log is of {v.name} "
                        "without relays: its .rrd shows its outputs")
    out = _output(config)
    for line in flight.describe():
        print(f"{config.tlog}: {line}")
    try:
        out, frames, poses = tlog_to_rrd(config.tlog, out, vehicle=vehicle, spawn=config.rerun_spawn, source=source,
                                         other=other)
    except RuntimeError as exc:  # Rerun's own file sink
        raise UserError(f"{out}: cannot write the recording ({exc})") from None
    reading = flight.reading
    if not reading.clean:
        how = "around" if reading.damaged_places else "up to"
        print(f"hil replay: {config.tlog}: {reading.summary()}; replayed {how} the damage", file=sys.stderr)
    if poses == 0:
        print(f"hil replay: {config.tlog}: no ATTITUDE messages: the recording has no vehicle pose", file=sys.stderr)
    print(f"{config.tlog}: {frames} messages, {poses} poses -> {out}")
    _print_wear(config.tlog, flight, vehicle)
    if config.console:
        return play_in_console(config.tlog, speed=config.speed or 1.0, vehicle=vehicle, source=source)
    return 0
