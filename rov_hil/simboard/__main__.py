"""`python -m rov_hil.simboard [--no-imu] [--no-baro] [--still] [--eeprom FILE] [--duration S]`

The emulated board on its own: builds the firmware and the emulator if stale, starts the
board with the model in the loop and prints the serial device to open (with `hil run
--port`, QGroundControl, MAVProxy...), then one line per relay change until Ctrl-C.
Errors are one line `simboard: ...` and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rov_hil.simboard", description=__doc__.splitlines()[2].strip())
    p.add_argument("--no-imu", action="store_true", help="no MPU-9250 on the bus")
    p.add_argument("--no-baro", action="store_true", help="no MS5837 on the bus")
    p.add_argument("--still", action="store_true", help="a still vehicle 1 m down instead of the model")
    p.add_argument("--eeprom", type=Path, default=None, metavar="FILE", help="keep the EEPROM in FILE")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")

    def one_line_error(message: str):
        p.exit(2, f"simboard: {message} (see python -m rov_hil.simboard --help)\n")

    p.error = one_line_error  # type: ignore[method-assign]
    args = p.parse_args(argv)
    from rov_hil.errors import UserError
    from rov_hil.simboard.board import SimBoard
    from rov_hil.simboard.relays import THRUSTERS, levels_from_pins, lights_on

    board = SimBoard(imu=not args.no_imu, baro=not args.no_baro, sensors="still" if args.still else "model",
                     eeprom=args.eeprom)
    try:
        path = board.start()
    except UserError as exc:
        print(f"simboard: {exc}", file=sys.stderr)
        return 2
    print(f"simboard: the board's USB serial port is {path} (115200 baud); Ctrl-C stops it", flush=True)
    seen = 0
    end = time.monotonic() + args.duration if args.duration else float("inf")
    try:
        while board.alive and time.monotonic() < end:
            pins = board.pins
            for ev in pins[seen:]:
                levels = ", ".join(f"{n} {lv:+d}" for n, lv in zip(THRUSTERS, levels_from_pins(ev.pins)))
                print(f"{ev.t_us / 1e6:10.6f} s  pins 0x{ev.pins:02x}  {levels}"
                      + ("  lights" if lights_on(ev.pins) else ""), flush=True)
            seen = len(pins)
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        board.stop()
    if not board.alive and board.record.exit_reason not in (None, "quit"):
        print(f"simboard: the board stopped: {board.last_error() or board.record.exit_reason}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
