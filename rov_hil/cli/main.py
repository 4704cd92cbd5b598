"""The `hil` command: one sub-command per module under rov_hil.cli.

Every error is one line `hil COMMAND: ...` and exit status 2: argparse's own (one line, see
rov_hil.cli.paths.one_line_errors), the output paths checked before any work starts
(rov_hil.cli.paths.check_outputs), and an OS error no command foresaw (the path and the reason).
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

from rov_hil.cli.paths import UserError, check_outputs, one_line_errors, os_error_text

# Each module exposes register(subparsers) and sets args.func(args) -> exit code.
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


def main(argv: list[str] | None = None) -> int:
    given = sys.argv[1:] if argv is None else argv
    # Each module registers the command of its own name (tests/test_cli_contract.py holds that).
    parser = build_parser(given[0] if given and f"rov_hil.cli.{given[0]}" in COMMAND_MODULES else None)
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
