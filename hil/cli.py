"""The `hil` command: one sub-command per module under hil.commands."""

from __future__ import annotations

import argparse
import importlib
import sys

# Each module exposes register(subparsers) and sets args.func(args) -> exit code.
COMMAND_MODULES = (
    "hil.commands.sim",
    "hil.commands.replay",
    "hil.commands.run",
    "hil.commands.identify",
    "hil.commands.estimate",
    "hil.commands.keygen",
    "hil.commands.mission",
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
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
