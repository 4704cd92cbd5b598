"""`hil run`: fly the vehicle over its MAVLink link, the real board or the emulated firmware.

    hil run --port /dev/ttyACM0 [--baud 115200]     the real board
    hil run --connect udpin:0.0.0.0:14550            over the network (udpin, udpout, tcp: ROV-LINK.md)
    hil run --sim                                    emulated firmware on a pty pair
    hil run --sim-board                              the compiled firmware on the emulated board (simavr)
    hil run --port /dev/ttyACM0 --hil                real board, simulated water
    --headless --duration S, --tlog PATH, --udp-out HOST:PORT

With a terminal and without --headless the pilot console (rov_hil.console.app.run_console)
takes over, if it is installed; otherwise, and with --headless, one status line a second:
armed, mode, depth, heading, relays, link health. Every run writes a two-way .tlog
(default logs/YYYYmmdd-HHMMSS.tlog).

Headless runs also write the 3D recording (.rrd) beside the .tlog, as the console does
(--no-rrd: none).

Unplugging: when the port goes away mid-run (USB cable, board reset) the run says so at
once, keeps the .tlog (every record is on disk as it is written) and opens the same path
again when the device is back; the vehicle's own GCS failsafe disarms it meanwhile.

Errors a user can fix are one line `hil run: ...` and exit code 2 (no such port, permission,
port busy, no heartbeat, only unreadable data, wrong options); a failure during the run
(the emulated firmware died) exits with 1.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import importlib.util
import math
import signal
import sys
import time
from datetime import datetime
from pathlib import Path

from rov_hil.cli.paths import InputFile, Name, Number, OutputFile, check_output, free_name
from rov_hil.errors import UserError
from rov_hil.sim.scripts import SCRIPTS

DEFAULT_LOGS = Path("logs")
RTT_PING_S = 2.0  # headless: a REQUEST_MESSAGE this often measures the command round trip
MAV_CMD_REQUEST_MESSAGE, MSG_SYS_STATUS = 512, 1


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
    p.add_argument("--baud", type=Number(int, above=0), default=115200, help="baud rate (default 115200)")
    p.add_argument("--headless", action="store_true", help="status lines instead of the console")
    p.add_argument("--duration", type=Number(float, above=0, unit="s"), default=None, metavar="S",
                   help="stop after S seconds (not with --script: a script has its own length)")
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
    p.add_argument("--seed", type=int, default=None, help="seed of the simulated sensor noise (with --sim or --hil)")
    p.add_argument("--speed", type=Number(float, above=0), default=1.0, metavar="X",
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
    p.add_argument("--connect-timeout", type=Number(float, above=0, unit="s"), default=5.0, metavar="S",
                   help="seconds to wait for the vehicle's first heartbeat (default 5)")
    p.add_argument("--signing-key", type=InputFile("signing key"), default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (make one with `hil keygen FILE`); the board needs the same "
                        "key; with --sim the emulated firmware gets it too")
    if importlib.util.find_spec("rov_hil.console") is not None:
        # The console's recording options (rov_hil.recording reads them from args).
        p.add_argument("--rerun-spawn", action="store_true", help="console: stream the flight to a live Rerun viewer")
        p.add_argument("--no-rrd", action="store_true", help="do not write a .rrd beside the .tlog")
        p.add_argument("--gamepad", default=None, metavar="auto|PATH|none",
                       help="console: fly with a gamepad beside the keyboard (Linux evdev): auto = the first "
                            "device with two sticks (the default when python-evdev is installed), a device path, "
                            "or none")
        p.add_argument("--gamepad-map", type=InputFile("gamepad mapping", (".toml",)), default=None, metavar="FILE",
                       help="console: the gamepad mapping, a TOML file (default: the packaged ArduSub-style one; "
                            "print it with `python -m rov_hil.console.gamepad mapping`)")
    p.set_defaults(func=run)

    def one_line_error(message: str):  # argparse's usage + error, as one line like every other error
        p.exit(2, f"hil run: {message} (see hil run --help)\n")

    p.error = one_line_error  # type: ignore[method-assign]


def run(args: argparse.Namespace) -> int:
    from rov_hil.link.mavlink_io import PortLost
    from rov_hil.model import VehicleFileError

    try:
        return _run(args)
    except RunFailure as exc:
        print(f"hil run: {exc}", file=sys.stderr)
        return 1
    except PortLost as exc:
        print(f"hil run: {exc}", file=sys.stderr)
        return 1
    except (UserError, VehicleFileError) as exc:
        print(f"hil run: {exc}", file=sys.stderr)
        return 2


class RunFailure(Exception):
    """Something broke during the run (exit code 1)."""


def default_tlog_path(folder: Path = DEFAULT_LOGS) -> Path:
    return folder / f"{datetime.now().strftime('%Y%m%d-%H%M%S')}.tlog"


def _check(args: argparse.Namespace) -> None:
    if args.baud <= 0:
        raise UserError(f"--baud must be positive, got {args.baud}")
    if args.duration is not None and not args.duration > 0:
        raise UserError("--duration must be positive")
    if not (args.speed > 0 and math.isfinite(args.speed)):
        raise UserError("--speed must be positive")
    if args.speed != 1.0 and not (args.sim or args.sim_board):
        raise UserError("--speed only applies to --sim and --sim-board: a real board runs in real time")
    if args.connect and args.baud != 115200:
        raise UserError("--baud applies to a serial --port; a network link (--connect) has none")
    if args.eeprom is not None and not args.sim_board:
        raise UserError("--eeprom only applies to --sim-board (a real board keeps its own EEPROM)")
    if not args.connect_timeout > 0:
        raise UserError("--connect-timeout must be positive")
    if args.script:
        from rov_hil.sim.scripts import SCRIPTS

        if args.script not in SCRIPTS:
            raise UserError(f"unknown script '{args.script}'; choose one of: {', '.join(SCRIPTS)}")
    _check_mode_options(args)
    _check_gamepad(args)


def _check_mode_options(args: argparse.Namespace) -> None:
    """Options that do not apply to the chosen mode are refused, never silently ignored."""
    if args.seed is not None and not (args.sim or getattr(args, "sim_board", False) or args.hil):
        raise UserError("--seed applies to the simulated sensor noise (--sim, --sim-board, --hil); "
                        "a real board has real noise")
    args.seed = 0 if args.seed is None else args.seed
    if args.script:
        if args.duration is not None:
            raise UserError(f"--duration does not apply to --script (the {args.script} script has its own length)")
        if args.hil:
            raise UserError("--script flies the vehicle's own sensors; not with --hil")


def _outputs(args: argparse.Namespace) -> Path:
    """The run's .tlog (and the .rrd beside it, unless --no-rrd), checked before anything connects.
    The default goes to logs/ (made if missing: that folder is the documented default) at the
    next free name; an explicit --tlog was checked by rov_hil.cli.main, and --force replaces it."""
    rrd = not getattr(args, "no_rrd", True)
    if args.tlog is None:
        DEFAULT_LOGS.mkdir(exist_ok=True)
        tlog = free_name(default_tlog_path())
        while rrd and tlog.with_suffix(".rrd").exists():
            tlog = free_name(tlog.with_name(tlog.stem + "-2.tlog"))
        return check_output(tlog)
    tlog = Path(args.tlog)
    if rrd:
        check_output(tlog.with_suffix(".rrd"), option="the .rrd beside --tlog", force=args.force)
    if args.force and tlog.exists():
        tlog.unlink()  # a .tlog is appended to (a reconnect continues it): --force starts it anew
    return tlog


def _check_gamepad(args: argparse.Namespace) -> None:
    """--gamepad / --gamepad-map, before anything connects: a mapping file that does not load, a
    device that cannot fly, an explicit --gamepad without python-evdev are one-line errors. The
    choice (and its one-line note) is kept in args.gamepad_choice for the console."""
    spec = getattr(args, "gamepad", None)
    map_path = getattr(args, "gamepad_map", None)
    if spec is None and map_path is None and not hasattr(args, "gamepad"):
        return  # no console installed: no gamepad options
    console = not (args.headless or args.script) and sys.stdin.isatty() and sys.stdout.isatty()
    if spec not in (None, "none") and (args.headless or args.script):
        raise UserError("--gamepad flies from the console: not with --headless or --script")
    from rov_hil.console.gamepad import GamepadUnavailable, MappingError
    from rov_hil.console.gamepad.mapping import load_mapping
    from rov_hil.console.gamepad.options import choose_gamepad

    try:
        if console:
            args.gamepad_choice = choose_gamepad(spec, map_path)
        elif map_path is not None:
            load_mapping(map_path)  # checked even where no console will use it
    except (MappingError, GamepadUnavailable) as exc:
        raise UserError(str(exc)) from None


def _run(args: argparse.Namespace) -> int:
    from rov_hil.link.network import parse_endpoint, parse_udp_target
    from rov_hil.link.pty_pair import SimVehicle
    from rov_hil.link.signing import load_key_file
    from rov_hil.link.vehicle_link import VehicleLink
    from rov_hil.model import load_vehicle

    _check(args)
    vehicle = load_vehicle(args.vehicle)
    if args.params is not None:
        from rov_hil.tune.workflow import link_params, upload_before_flight

        params = link_params(args.params, vehicle)  # checked before anything connects
    udp = parse_udp_target(args.udp_out) if args.udp_out else None
    endpoint = parse_endpoint(args.connect) if args.connect else None
    key = load_key_file(args.signing_key) if args.signing_key else None
    tlog_path = _outputs(args)

    sim = None
    link = None
    previous = signal.signal(signal.SIGTERM, _sigterm)
    try:
        if args.sim:
            sim = SimVehicle(baud=args.baud, speed=args.speed, vehicle=args.vehicle, seed=args.seed,
                             hil_sensors=args.hil, signing_key=args.signing_key)
            path = sim.start()
        elif args.sim_board:
            from rov_hil.simboard import SimBoard

            # The board boots with the key in its EEPROM, as after a SETUP_SIGNING.
            sim = SimBoard(baud=args.baud, speed=args.speed, vehicle=args.vehicle, seed=args.seed,
                           sensors="hil" if args.hil else "model", signing_key=key, eeprom=args.eeprom)
            path = sim.start()
        elif endpoint is not None:
            path = endpoint.url
        else:
            path = args.port
        options = dict(tlog=tlog_path, udp_out=udp, heartbeat_period_s=1.0 / args.speed, signing_key=key)
        if endpoint is not None:
            link = VehicleLink.connect(endpoint, **options)
        else:
            link = VehicleLink.open(path, args.baud, **options)
        for warning in (getattr(link.port, "warning", None), link.udp.warning if link.udp is not None else None):
            if warning:
                print(f"hil run: {warning}", file=sys.stderr, flush=True)
        try:
            hb = link.wait_heartbeat(args.connect_timeout)
        except UserError:
            if sim is not None and not sim.alive:
                raise RunFailure(f"the {_what(sim)} exited: {sim.last_error() or 'no message'}") from None
            raise
        where = f"{_what(sim)} on {path}" if sim else path
        if endpoint is None:
            where += f" at {args.baud} baud"
        print(f"hil run: vehicle {hb.mode_name} {'ARMED' if hb.armed else 'disarmed'} on {where}; "
              f"tlog {tlog_path}" + (f"; forwarding to udp {udp[0]}:{udp[1]}" if udp else ""), flush=True)
        if args.params is not None:
            upload_before_flight(link, params, vehicle, say=lambda text: print(f"hil run: {text}", flush=True))
        bridge = None
        consumer_link = link
        if args.hil:
            from rov_hil.sim.hil_bridge import BridgedLink, HilBridge

            bridge = HilBridge(link, vehicle, seed=args.seed, speed=args.speed)
            consumer_link = BridgedLink(link, bridge)
        if args.script:
            return _script(link, args, tlog_path, vehicle)
        console = None if args.headless else _console()
        if console is not None:
            args.vehicle_obj = vehicle
            args.tlog = tlog_path  # the console records its .rrd beside it, also through a BridgedLink
            if importlib.util.find_spec("rov_hil.recording") is not None:
                importlib.import_module("rov_hil.recording")  # Rerun's objects, before settling
            settle_heap()
            return int(console(consumer_link, args) or 0)
        rec = _recorder(args, tlog_path, vehicle)
        settle_heap()
        return _headless(link, bridge, sim, args, rec)
    except KeyboardInterrupt:
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        if link is not None:
            records = link.tlog.records if link.tlog is not None else 0
            link.close()
            print(f"hil run: {records} records in {tlog_path}", flush=True)
        if sim is not None:
            sim.stop()


def _what(sim) -> str:
    """What the run started: 'emulated firmware' (firmware_sim) or 'emulated board' (simboard)."""
    return getattr(sim, "description", "emulated firmware")


def _sigterm(signum, frame):
    raise KeyboardInterrupt


def settle_heap() -> None:
    """Keep the start-up's objects (modules of Textual, Rerun, numpy, pymavlink's tables) out
    of the garbage collector's full passes: those never become garbage, and walking them
    made every full pass stop all threads, the link loop too, for 120-160 ms (measured in
    bench/bench_soak.py at 20x, where that is 3 vehicle seconds: the pilot-input failsafe);
    with them frozen a full pass takes 10-35 ms."""
    gc.collect()
    gc.freeze()


def _console():
    """rov_hil.console.app.run_console when a terminal is attached and the console exists."""
    if not (sys.stdout.isatty() and sys.stdin.isatty()):
        return None
    try:
        mod = importlib.import_module("rov_hil.console.app")
    except ModuleNotFoundError as exc:
        if exc.name in ("rov_hil.console", "rov_hil.console.app"):
            print("hil run: no console installed (rov_hil.console.app): status lines instead", file=sys.stderr)
            return None
        raise
    return getattr(mod, "run_console", None)


def _recorder(args, tlog_path: Path, vehicle):
    """The headless run's .rrd beside the .tlog, as the console records it (None: --no-rrd,
    or no groundstation installed). A recording that cannot start must not stop the run."""
    if getattr(args, "no_rrd", True) or importlib.util.find_spec("rov_hil.console") is None:
        return None
    try:
        from rov_hil.recording import recorder_for_run

        return recorder_for_run(args, tlog_path, vehicle=vehicle)
    except Exception as exc:
        print(f"hil run: no 3D recording: {exc}", file=sys.stderr)
        return None


def _script(link, args, tlog_path: Path, vehicle) -> int:
    """A named manoeuvre over the live link: metrics from telemetry, the .rrd as every run writes it."""
    from rov_hil.sim.scripts import run_script

    rec = _recorder(args, tlog_path, vehicle)
    try:
        run_script(link, args.script, speed=args.speed, on_frames=rec.on_frames if rec is not None else None)
    finally:
        if rec is not None:
            rec.close()
            if getattr(rec, "path", None):
                print(f"3D recording: {rec.path}", flush=True)
    return 0


def _headless(link, bridge, sim, args, rec=None) -> int:
    try:
        return _headless_loop(link, bridge, sim, args, rec)
    finally:
        if rec is not None:
            rec.close()
            if getattr(rec, "path", None):
                print(f"3D recording: {rec.path}", flush=True)


def _headless_loop(link, bridge, sim, args, rec) -> int:
    from rov_hil.link.mavlink_io import PortLost
    from rov_hil.telemetry import CommandLong, StatusText

    start = time.monotonic()
    end = start + args.duration if args.duration else math.inf
    next_status = start + 1.0
    next_ping = start
    while True:
        now = time.monotonic()
        if now >= end:
            break
        if now >= next_ping:
            # A request the firmware answers with an ACK and one SYS_STATUS: the status
            # line's command round trip (rtt) is measured, not left blank.
            next_ping = now + RTT_PING_S
            try:
                link.send(CommandLong(MAV_CMD_REQUEST_MESSAGE, (float(MSG_SYS_STATUS),) + (0.0,) * 6,
                                      link.target_system, link.target_component))
            except PortLost:
                pass  # the poll below notices and says so; the link reopens by itself
        try:
            frames = link.poll(min(0.02, max(0.0, end - now)))
        except PortLost:
            frames = []
            if sim is not None:
                _wait_for_exit(sim, 1.0)  # a vanished pty usually means the firmware died
        for note in link.take_notices():
            print(f"hil run: {note}", flush=True)
        if bridge is not None:
            bridge.update(frames)
        if rec is not None and frames:
            rec.on_frames(frames)
        for f in frames:
            if isinstance(f.record, StatusText) and f.src_system == link.target_system:
                print(f"vehicle: {f.record.text}", flush=True)
        if sim is not None and not sim.alive:
            raise RunFailure(f"the {_what(sim)} exited: {sim.last_error() or 'no message'}")
        if now >= next_status:
            next_status += 1.0
            print(status_line(link, bridge, now - start), flush=True)
    return 0


def _wait_for_exit(sim, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while sim.alive and time.monotonic() < deadline:
        time.sleep(0.02)


def status_line(link, bridge, t_s: float) -> str:
    """armed, mode, depth, heading, relays, link health: one line."""
    from rov_hil.telemetry import Attitude, Heartbeat, ScaledPressure2, ServoOutputRaw, VfrHud

    hb = link.latest(Heartbeat)
    sp = link.latest(ScaledPressure2)
    att = link.latest(Attitude)
    hud = link.latest(VfrHud)
    srv = link.latest(ServoOutputRaw)
    h = link.health()
    state = ("ARMED" if hb.armed else "disarmed") + f" {hb.mode_name}" if hb else "no heartbeat"
    if hb is not None and hb.system_status == 5:
        state += " FAILSAFE"
    depth = f"{sp.depth_m:5.2f} m" if sp else "  -  "
    if att is not None:
        heading = f"{round(math.degrees(att.yaw_rad)) % 360:3d} deg"
    elif hud is not None:
        heading = f"{hud.heading_deg:3d} deg"
    else:
        heading = " - "
    relays = " ".join(f"{lv:+d}" if lv else " 0" for lv in srv.levels) if srv else "-"
    total = sum(h.rates_hz.values())
    hb_age = "never" if h.heartbeat_age_s is None else f"{h.heartbeat_age_s:.1f} s"
    rtt = "-" if h.command_rtt_s is None else f"{h.command_rtt_s * 1000:.0f} ms"
    line = (f"t {t_s:6.1f} s | {state} | depth {depth} | heading {heading} | relays {relays} | "
            f"link: hb {hb_age}, {total:.0f} msg/s, loss {h.loss_pct:.1f} %, bad {h.bad_bytes + h.crc_errors}, "
            f"rtt {rtt}")
    if h.signed:
        line += ", signed"
    if h.signature_rejects:
        line += f", refused {h.signature_rejects} (signing)"
    if not h.connected:
        line += " | DISCONNECTED, reconnecting"
    elif h.link_lost:
        line += " | LINK LOST"
    if bridge is not None:
        s = bridge.snapshot()
        n, e, d = s.position_ned_m
        line += f" | hil model N {n:.2f} E {e:.2f} D {d:.2f} m, {bridge.sensor_messages} HIL_SENSOR"
    return line
