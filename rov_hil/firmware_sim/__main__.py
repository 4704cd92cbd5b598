"""`python -m rov_hil.firmware_sim --port DEVICE [--baud 115200] [--vehicle FILE] [--seed N] [--speed X]`.

DEVICE is a serial device path (a pty slave, a USB-serial adapter), opened through
rov_hil.link.serial_port.SerialPort, or `fd:N`, an inherited file descriptor such as the master end of
a pty pair (what rov_hil.link.pty_pair.SimVehicle passes, so that the ground station opens the slave
path through the same pyserial code as a real /dev/ttyACM0).

Every error is one line `firmware_sim: ...` and exit code 2, wrong options included.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m rov_hil.firmware_sim",
                                description="Emulated firmware of AMC ROV-IV's board on a serial device.")
    p.add_argument("--port", required=True, metavar="DEVICE", help="serial device path, or fd:N (inherited descriptor)")
    p.add_argument("--baud", type=int, default=115200, help="UART baud rate the firmware paces to (default 115200)")
    p.add_argument("--vehicle", type=Path, default=None, metavar="FILE", help="vehicle file (default AMC ROV-IV)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    p.add_argument("--speed", type=float, default=1.0, metavar="X", help="vehicle clock / wall clock (default 1)")
    p.add_argument("--hil-sensors", action="store_true",
                   help="hardware-in-the-loop board: internal plant off, read HIL_SENSOR from the bridge")
    p.add_argument("--no-noise", action="store_true", help="ideal sensors")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="set a parameter at boot")
    p.add_argument("--state", default=None, metavar="PATH",
                   help="relay operation counts kept across power cycles (default "
                        "$XDG_STATE_HOME/rov-hil/relay_ops.json, else ~/.local/state/rov-hil/relay_ops.json; "
                        "'none' keeps nothing)")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (from `hil keygen`); unsigned, wrongly signed and replayed "
                        "commands are then refused")
    p.add_argument("--start-attitude", default=None, metavar="ROLL,PITCH,YAW",
                   help="start the plant at this attitude [deg] (default level)")
    p.add_argument("--start-rates", default=None, metavar="P,Q,R",
                   help="start the plant turning at these body rates [rad/s] (default at rest)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S wall seconds")
    p.add_argument("--stats-json", default=None, metavar="PATH", help="write run statistics here at exit")
    p.add_argument("--ready-fd", type=int, default=None, metavar="N",
                   help="write one byte to this inherited descriptor once the firmware serves its port")
    p.add_argument("--stats-every", type=float, default=None, metavar="S",
                   help="with --stats-json: also rewrite it every S wall seconds while running")

    def one_line_error(message: str):
        p.exit(2, f"firmware_sim: {message} (see python -m rov_hil.firmware_sim --help)\n")

    p.error = one_line_error  # type: ignore[method-assign]
    return p


def _triple(text: str | None, option: str) -> tuple[float, float, float] | None:
    import math

    if text is None:
        return None
    parts = text.split(",")
    try:
        values = tuple(float(v) for v in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{option} wants three finite numbers A,B,C, got {text!r}")
    return values  # type: ignore[return-value]


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import math

    from rov_hil.errors import UserError
    from rov_hil.firmware_sim.board import START_DEPTH_M, Board
    from rov_hil.firmware_sim.runner import Runner, die_with_parent, install_signal_handlers, write_stats
    from rov_hil.firmware_sim.uart import FdTransport, PortTransport, Uart
    from rov_hil.link.signing import load_key_file
    from rov_hil.model import VehicleFileError, initial_state, load_vehicle
    from rov_hil.sim.sensors import SensorNoise

    def fail(msg: str) -> int:
        print(f"firmware_sim: {msg}", file=sys.stderr)
        return 2

    if args.baud <= 0:
        return fail("--baud must be positive")
    if not (args.speed > 0 and math.isfinite(args.speed)):
        return fail("--speed must be positive")
    if args.stats_every is not None and not (args.stats_every > 0 and args.stats_json):
        return fail("--stats-every wants a positive number of seconds and --stats-json")
    try:
        attitude = _triple(args.start_attitude, "--start-attitude")
        body_rates = _triple(args.start_rates, "--start-rates")
        if (attitude or body_rates) and args.hil_sensors:
            raise ValueError("--start-attitude/--start-rates set the internal plant, which --hil-sensors turns off")
        vehicle = load_vehicle(args.vehicle)
        key = load_key_file(args.signing_key) if args.signing_key else None
        from rov_hil.firmware_sim.relay_ops import RelayOpsStore, default_state_path

        state_path = None if args.state == "none" else (args.state or default_state_path())
        relay_state = RelayOpsStore(state_path)
        board = Board(vehicle, seed=args.seed, hil_sensors=args.hil_sensors, speed=args.speed, signing_key=key,
                      relay_state=relay_state,
                      noise=SensorNoise.ideal() if args.no_noise else None)
        board.params.override(args.param)
        if attitude or body_rates:
            euler = tuple(math.radians(a) for a in (attitude or (0.0, 0.0, 0.0)))
            nu = (0.0, 0.0, 0.0) + tuple(body_rates or (0.0, 0.0, 0.0))
            board.sim.reset(initial_state((0.0, 0.0, START_DEPTH_M), euler, nu), board.t_s)
        if args.port.startswith("fd:"):
            try:
                transport = FdTransport(int(args.port[3:]))
            except (ValueError, OSError) as exc:
                return fail(f"--port {args.port}: not an open file descriptor ({exc})")
        else:
            transport = PortTransport(args.port, args.baud)
    except (UserError, VehicleFileError, ValueError) as exc:
        return fail(str(exc))
    die_with_parent()
    uart = Uart(transport, args.baud)
    runner = Runner(board, uart, speed=board.params["SIM_SPEED"])
    runner.stats_path, runner.stats_every_s = args.stats_json, args.stats_every
    install_signal_handlers(runner)
    if args.ready_fd is not None:  # the law is loaded and the port open: the clock starts now
        try:
            os.write(args.ready_fd, b"R")
            os.close(args.ready_fd)
        except OSError:
            pass  # the starter stopped listening: the vehicle serves all the same
    stats = runner.run(args.duration)
    transport.close()
    write_stats(stats, args.stats_json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
