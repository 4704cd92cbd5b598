"""`hil run`: fly the vehicle over its MAVLink link, the real board or the emulated firmware.

    hil run --port /dev/ttyACM0 [--baud 115200]     the real board
    hil run --connect udpin:0.0.0.0:14550            over the network (udpin, udpout, tcp: ROV-LINK.md)
    hil run --sim                                    emulated firmware on a pty pair
    hil run --sim-board                              the compiled firmware on the emulated board (simavr)
    hil run --port /dev/ttyACM0 --hil                real board, simulated water
    --headless --duration S, --tlog PATH, --udp-out HOST:PORT

With a terminal and without --headless the pilot console (rov_hil.console.app.run_console)
takes over; otherwise, and with --headless, one status line a second (rov_hil.cli.headless).
Every run writes a two-way .tlog (default logs/YYYYmmdd-HHMMSS.tlog) and the 3D recording
(.rrd) beside it (--no-rrd: none). The .tlog begins when the vehicle answers: a run refused
before that (no such port, no heartbeat) leaves no file, and an existing --tlog replaced
with --force stays whole until then.

Unplugging: when the port goes away mid-run (USB cable, board reset) the run says so at
once, keeps the .tlog (every record is on disk as it is written) and opens the same path
again when the device is back; the vehicle's own GCS failsafe disarms it meanwhile.

Errors a user can fix are one line `hil run: ...` and exit code 2 (no such port, permission,
port busy, no heartbeat, only unreadable data, wrong options); a failure during the run
(the emulated firmware died) exits with 1.
"""

from __future__ import annotations

import signal
import sys
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.headless import emulator_name, fly_headless, fly_script, settle_heap
from rov_hil.cli.options import BAUD_RATES, SPEED_MAX, WEEK_S, InputFile, Name, Number, OutputFile, seed_option
from rov_hil.cli.paths import check_output, free_name
from rov_hil.errors import RunFailure, UserError
from rov_hil.sim.scripts import SCRIPTS

DEFAULT_LOGS = Path("logs")


@dataclass(frozen=True)
class RunConfig:
    port: str | None = None
    sim: bool = False
    sim_board: bool = False
    connect: str | None = None
    baud: int = 115200
    headless: bool = False
    duration_s: float | None = None
    tlog: Path | None = None
    force: bool = False
    udp_out: str | None = None
    hil: bool = False
    vehicle: Path | None = None
    seed: int | None = None
    speed: float = 1.0
    eeprom: Path | None = None
    script: str | None = None
    params: Path | None = None
    connect_timeout_s: float = 5.0
    signing_key: Path | None = None
    rerun_spawn: bool = False
    no_rrd: bool = False
    gamepad: str | None = None
    gamepad_map: Path | None = None


_NOT_WITHOUT_CONSOLE = ("headless", "script")
RULES = (
    Rule("speed", "--speed only applies to --sim and --sim-board: a real board runs in real time",
         only_with=("sim", "sim_board")),
    Rule("baud", "--baud applies to a serial --port; a network link (--connect) has none", not_with=("connect",)),
    Rule("eeprom", "--eeprom only applies to --sim-board (a real board keeps its own EEPROM)",
         only_with=("sim_board",)),
    Rule("seed", "--seed applies to the simulated sensor noise (--sim, --sim-board, --hil); "
                 "a real board has real noise", only_with=("sim", "sim_board", "hil")),
    Rule("duration_s", "--duration does not apply to --script (the {script} script has its own length)",
         not_with=("script",)),
    Rule("hil", "--script flies the vehicle's own sensors; not with --hil", not_with=("script",)),
    Rule("gamepad", "--gamepad flies from the console: not with --headless or --script", not_with=_NOT_WITHOUT_CONSOLE,
         inert=("none",)),
    Rule("gamepad_map", "--gamepad-map maps the console's gamepad: not with --headless or --script",
         not_with=_NOT_WITHOUT_CONSOLE),
    Rule("gamepad_map", "--gamepad-map maps a gamepad: not with --gamepad none", not_with=("gamepad=none",)),
    Rule("force", "--force replaces an existing --tlog: give one (the default log is always a new name)",
         only_with=("tlog",)),
)


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="fly the vehicle over MAVLink (real board, or --sim for the emulated firmware)",
        description="Connect to the vehicle over its serial MAVLink link (ROV-LINK.md), record a two-way .tlog, "
                    "and show the pilot console or, headless, a status line a second.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", metavar="DEVICE", help="serial device of the board, e.g. /dev/ttyACM0")
    src.add_argument("--sim", action="store_true",
                     help="start the emulated firmware on a pty pair and fly it through the same serial code")
    src.add_argument("--sim-board", action="store_true",
                     help="run the compiled firmware (firmware/build/rov.elf) on the emulated Arduino Mega (simavr), "
                          "its sensors fed from the model (or, with --hil, by HIL_SENSOR), and fly it through the "
                          "same serial code")
    src.add_argument("--connect", metavar="URL",
                     help="a network link: udpin:HOST:PORT (listen), udpout:HOST:PORT (send to a router or "
                          "MAVProxy) or tcp:HOST:PORT (e.g. MAVProxy's tcpin, mavlink-router's 5760)")
    p.add_argument("--baud", type=Number(int, at_least=BAUD_RATES[0], at_most=BAUD_RATES[1]), default=115200,
                   help="baud rate (default 115200)")
    p.add_argument("--headless", action="store_true", help="status lines instead of the console")
    p.add_argument("--duration", dest="duration_s", type=Number(float, above=0, at_most=WEEK_S, unit="s"),
                   default=None, metavar="S", help="stop after S seconds (not with --script: a script has its own "
                                                   "length)")
    p.add_argument("--tlog", type=OutputFile("flight log", (".tlog",), option="--tlog"), default=None, metavar="PATH",
                   help="flight log (default: logs/YYYYmmdd-HHMMSS.tlog, the next free name)")
    p.add_argument("--force", action="store_true", help="replace an existing --tlog (and the .rrd beside it)")
    p.add_argument("--udp-out", default=None, metavar="HOST:PORT",
                   help="forward to QGroundControl/MAVProxy over UDP, both ways (host defaults to 127.0.0.1)")
    p.add_argument("--hil", action="store_true",
                   help="hardware in the loop: run the model here, feed the board HIL_SENSOR, "
                        "drive the simulated thrusters from its relays")
    p.add_argument("--vehicle", type=InputFile("vehicle"), default=None, metavar="FILE",
                   help="vehicle file (default AMC ROV-IV)")
    p.add_argument("--seed", default=None, **seed_option("seed of the simulated sensor noise (with --sim or --hil)"))
    p.add_argument("--speed", type=Number(float, above=0, at_most=SPEED_MAX), default=1.0, metavar="X",
                   help="with --sim (or --sim-board, as far as simavr keeps up): run the emulated vehicle X times "
                        "faster than real time")
    p.add_argument("--eeprom", type=OutputFile("EEPROM image", replaces=True, option="--eeprom"), default=None,
                   metavar="FILE",
                   help="with --sim-board: keep the board's EEPROM (parameters, signing key, relay counters) in FILE "
                        "across runs")
    p.add_argument("--script", default=None, metavar="NAME", type=Name("script", SCRIPTS),
                   help=f"fly a named manoeuvre headless and print its metrics: {', '.join(SCRIPTS)}")
    p.add_argument("--params", type=InputFile("parameter file"), default=None, metavar="FILE",
                   help="set these parameters on the vehicle (PARAM_SET, each read back) before flying: a "
                        "`hil tune` file, MAVProxy's NAME VALUE lines; names the vehicle lacks are said and skipped")
    p.add_argument("--connect-timeout", dest="connect_timeout_s", type=Number(float, above=0, at_most=600, unit="s"),
                   default=5.0, metavar="S", help="seconds to wait for the vehicle's first heartbeat (default 5)")
    p.add_argument("--signing-key", type=InputFile("signing key"), default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (make one with `hil keygen FILE`); the board needs the same "
                        "key; with --sim the emulated firmware gets it too")
    p.add_argument("--rerun-spawn", action="store_true",
                   help="stream the flight to a live Rerun viewer (with --no-rrd: the viewer only)")
    p.add_argument("--no-rrd", action="store_true", help="do not write a .rrd beside the .tlog")
    p.add_argument("--gamepad", default=None, metavar="auto|PATH|none",
                   help="console: fly with a gamepad beside the keyboard (Linux evdev): auto = the first "
                        "device with two sticks (the default when python-evdev is installed), a device path, "
                        "or none")
    p.add_argument("--gamepad-map", type=InputFile("gamepad mapping", (".toml",)), default=None, metavar="FILE",
                   help="console: the gamepad mapping, a TOML file (default: the packaged ArduSub-style one; "
                        "print it with `python -m rov_hil.console.gamepad mapping`)")
    declare(p, RunConfig, run, RULES)


def run(config: RunConfig) -> int:
    from rov_hil.link.serial_port import PortLost

    try:
        return _run(config)
    except PortLost as exc:  # the port went away for good during the run
        raise RunFailure(str(exc)) from None


def default_tlog_path(folder: Path = DEFAULT_LOGS) -> Path:
    return folder / f"{datetime.now().strftime('%Y%m%d-%H%M%S')}.tlog"


def _tlog_path(config: RunConfig) -> Path:
    """The run's .tlog (and the .rrd beside it, unless --no-rrd), checked before anything
    connects. The default goes to logs/ (made when the log begins: that folder is the
    documented default) at the next free name; an explicit --tlog was checked by
    rov_hil.cli.main, and --force replaces it."""
    rrd = not config.no_rrd
    inputs = (config.vehicle, config.signing_key, config.gamepad_map, config.params)
    if config.tlog is None:
        tlog = free_name(default_tlog_path())
        while rrd and tlog.with_suffix(".rrd").exists():
            tlog = free_name(tlog.with_name(tlog.stem + "-2.tlog"))
        if DEFAULT_LOGS.is_dir():
            return check_output(tlog)
        check_output(DEFAULT_LOGS, is_dir=True)
        return tlog
    if rrd:
        check_output(config.tlog.with_suffix(".rrd"), option="the .rrd beside --tlog", force=config.force,
                     inputs=inputs)
    return config.tlog


def _gamepad(config: RunConfig, console: bool):
    """--gamepad / --gamepad-map, before anything connects: a mapping file that does not load, a
    device that cannot fly, an explicit --gamepad without python-evdev are one-line errors.
    The console's choice (rov_hil.console.gamepad.options.GamepadChoice), or None."""
    from rov_hil.console.gamepad.mapping import load_mapping
    from rov_hil.console.gamepad.options import choose_gamepad

    if console:
        return choose_gamepad(config.gamepad, config.gamepad_map)
    if config.gamepad_map is not None:
        load_mapping(config.gamepad_map)  # checked even where no console will use it (no terminal)
    return None


def _wants_console(config: RunConfig) -> bool:
    return not (config.headless or config.script) and sys.stdin.isatty() and sys.stdout.isatty()


def _run(config: RunConfig) -> int:
    from rov_hil.link.network import parse_endpoint, parse_udp_target
    from rov_hil.link.pty_pair import SimVehicle
    from rov_hil.link.signing import load_key_file
    from rov_hil.link.tlog import TlogWriter
    from rov_hil.link.vehicle_link import VehicleLink
    from rov_hil.model import load_vehicle

    vehicle = load_vehicle(config.vehicle)
    params = None
    if config.params is not None:
        from rov_hil.tune.workflow import link_params

        params = link_params(config.params, vehicle)  # checked before anything connects
    udp = parse_udp_target(config.udp_out) if config.udp_out else None
    endpoint = parse_endpoint(config.connect) if config.connect else None
    key = load_key_file(config.signing_key) if config.signing_key else None
    console = _wants_console(config)
    gamepad = _gamepad(config, console)
    tlog_path = _tlog_path(config)
    tlog = TlogWriter(tlog_path, held=True, replace=config.force)
    seed = config.seed or 0

    sim = None
    link = None
    previous = signal.signal(signal.SIGTERM, _sigterm)
    try:
        if config.sim:
            sim = SimVehicle(baud=config.baud, speed=config.speed, vehicle=config.vehicle, seed=seed,
                             hil_sensors=config.hil, signing_key=config.signing_key)
            path = sim.start()
        elif config.sim_board:
            from rov_hil.simboard import SimBoard

            # The board boots with the key in its EEPROM, as after a SETUP_SIGNING.
            sim = SimBoard(baud=config.baud, speed=config.speed, vehicle=config.vehicle, seed=seed,
                           sensors="hil" if config.hil else "model", signing_key=key, eeprom=config.eeprom)
            path = sim.start()
        elif endpoint is not None:
            path = endpoint.url
        else:
            path = config.port
        options = dict(tlog=tlog, udp_out=udp, heartbeat_period_s=1.0 / config.speed, signing_key=key)
        if endpoint is not None:
            link = VehicleLink.connect(endpoint, **options)
        else:
            link = VehicleLink.open(path, config.baud, **options)
        for warning in (getattr(link.port, "warning", None), link.udp.warning if link.udp is not None else None):
            if warning:
                print(f"hil run: {warning}", file=sys.stderr, flush=True)
        try:
            hb = link.wait_heartbeat(config.connect_timeout_s)
        except UserError:
            if sim is not None and not sim.alive:
                raise RunFailure(f"the {emulator_name(sim)} exited: {sim.last_error() or 'no message'}") from None
            raise
        tlog.begin()
        where = f"{emulator_name(sim)} on {path}" if sim else path
        if endpoint is None:
            where += f" at {config.baud} baud"
        print(f"hil run: vehicle {hb.mode_name} {'ARMED' if hb.armed else 'disarmed'} on {where}; "
              f"tlog {tlog_path}" + (f"; forwarding to udp {udp[0]}:{udp[1]}" if udp else ""), flush=True)
        if params is not None:
            from rov_hil.tune.workflow import upload_before_flight

            upload_before_flight(link, params, vehicle, say=lambda text: print(f"hil run: {text}", flush=True))
        return _fly(config, link, sim, vehicle, tlog_path, console, gamepad)
    except KeyboardInterrupt:
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        if link is not None:
            link.close()
        tlog.close()
        if tlog.begun:
            print(f"hil run: {tlog.records} records in {tlog_path}", flush=True)
        if sim is not None:
            sim.stop()


def _fly(config: RunConfig, link, sim, vehicle, tlog_path: Path, console: bool, gamepad) -> int:
    """The connected run: a script, the console or status lines, recording the .rrd throughout."""
    from rov_hil.recording import recorder_for_run

    bridge = None
    consumer_link = link
    if config.hil:
        from rov_hil.sim.hil_bridge import BridgedLink, HilBridge

        bridge = HilBridge(link, vehicle, seed=config.seed or 0, speed=config.speed)
        consumer_link = BridgedLink(link, bridge)
    try:  # a recording that cannot start must not keep the pilot off the vehicle
        rec = recorder_for_run(tlog_path, rrd=not config.no_rrd, spawn=config.rerun_spawn, vehicle=vehicle)
    except Exception as exc:
        print(f"hil run: no 3D recording: {exc}", file=sys.stderr)
        rec = None
    try:
        if config.script:
            fly_script(link, config.script, speed=config.speed, recorder=rec)
            return 0
        if console:
            from rov_hil.console import app

            settle_heap()
            # Looked up here, on the module: the one entry point a run hands the link to.
            return int(app.run_console(consumer_link, vehicle=vehicle, recorder=rec, gamepad=gamepad,
                                       duration_s=config.duration_s) or 0)
        settle_heap()
        return fly_headless(link, bridge, sim, duration_s=config.duration_s, recorder=rec)
    finally:
        if rec is not None:
            rec.close()
            if rec.path is not None:
                print(f"3D recording: {rec.path}", flush=True)


def _sigterm(signum, frame):
    raise KeyboardInterrupt
