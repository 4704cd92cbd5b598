"""The `hil` command: one sub-command per module under rov_hil.cli.

Each module registers its command and declares it (rov_hil.cli.command.declare): a frozen
config, the rules of which options apply together, the function that runs it. main parses,
builds the config, checks the rules and every output (rov_hil.cli.paths.check_outputs)
before any work starts, and runs the command. Every error is one line `hil COMMAND: ...`:
argparse's own (rov_hil.cli.options.one_line_errors), a UserError from anywhere below
(exit status 2), a RunFailure during the run (exit status 1), and an OS error no command
foresaw (the path and the reason, exit status 2).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# The commands parallelise with processes (the diagnosis's fits, the campaign's Dask workers);
# BLAS threads on top of them only spin against each other on a small machine (a 6-minute
# diagnosis spent a third more CPU than wall time in them). Set before numpy is imported; a
# user's own setting stands.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from rov_hil.cli.options import one_line_errors
from rov_hil.cli.paths import check_outputs, os_error_text
from rov_hil.errors import RunFailure, UserError

# Each module exposes register(subparsers) and declares its command(s).
COMMAND_MODULES = (
    "rov_hil.cli.sim",
    "rov_hil.cli.replay",
    "rov_hil.cli.run",
    "rov_hil.cli.identify",
    "rov_hil.cli.estimate",
    "rov_hil.cli.keygen",
    "rov_hil.cli.mission",
    "rov_hil.cli.vehicle",
    "rov_hil.cli.diagnose",
    "rov_hil.cli.campaign",
    "rov_hil.cli.tune",
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole parser, or with `only` (a command's name) that command's alone: its module is
    the only one imported, so `hil diagnose` does not pay for identify's scipy and matplotlib
    (about 2 s of start-up)."""
    parser = argparse.ArgumentParser(
        prog="hil",
        description="AMC ROV-IV: simulate, fly, record and diagnose a relay-driven ROV.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        if only is None or name == f"rov_hil.cli.{only}":
            importlib.import_module(name).register(sub)
    one_line_errors(parser)
    return parser


def _command_parser(parser: argparse.ArgumentParser, given: list[str]) -> argparse.ArgumentParser:
    """The innermost sub-parser the words of `given` name (`hil campaign sweep` -> its parser)."""
    words = iter(given)
    while True:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            return parser
        word = next((w for w in words if w in subs[0].choices), None)
        if word is None:
            return parser
        parser = subs[0].choices[word]


def main(argv: list[str] | None = None) -> int:
    given = sys.argv[1:] if argv is None else argv
    # Each module registers the command of its own name (tests/test_cli_contract.py holds that).
    parser = build_parser(given[0] if given and f"rov_hil.cli.{given[0]}" in COMMAND_MODULES else None)
    try:
        args, extra = parser.parse_known_args(given)
        if extra:  # said by the command that was given them, not by `hil`
            _command_parser(parser, given).error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # --help (0) or a one-line usage error (2): a return code like any other
        return exc.code if isinstance(exc.code, int) else 2
    declared = getattr(args, "declared", None)
    if declared is None:
        parser.print_help()
        return 2
    prog = f"hil {args.command}"
    try:
        config = declared.config_from(args)
        declared.check(config)
        check_outputs(config)
        return int(declared.run(config) or 0)
    except UserError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except RunFailure as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the last net: one line naming the path, never a traceback
        print(f"{prog}: {os_error_text(None, exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
