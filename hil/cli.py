"""The `hil` command: one sub-command per module under hil.commands.

Every error is one line `hil COMMAND: ...` and exit status 2: argparse's own (one line, see
hil.commands.paths.one_line_errors), the output paths checked before any work starts
(hil.commands.paths.check_outputs), and an OS error no command foresaw (the path and the reason).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hil.commands.paths import UserError, check_outputs, one_line_errors, os_error_text

# Each module exposes register(subparsers) and sets args.func(args) -> exit code.
COMMAND_MODULES = (
    "hil.commands.sim",
    "hil.commands.replay",
    "hil.commands.run",
    "hil.commands.identify",
    "hil.commands.estimate",
    "hil.commands.keygen",
    "hil.commands.mission",
    "hil.commands.vehicle",
    "hil.commands.diagnose",
    "hil.commands.campaign",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hil",
        description="AMC ROV-IV: simulate, fly, record and diagnose a relay-driven ROV.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    one_line_errors(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a one-line usage error (2): a return code like any other
        return exc.code if isinstance(exc.code, int) else 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    prog = f"hil {args.command}"
    try:
        check_outputs(args)
    except UserError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("hil: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the last net: one line naming the path, never a traceback
        print(f"{prog}: {os_error_text(None, exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
