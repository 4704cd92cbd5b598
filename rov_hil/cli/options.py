"""The argument types every command declares its options with, so that argparse checks them
where they enter and the CLI contract test (tests/test_cli_contract.py) knows what each is:

    p.add_argument("--vehicle", type=InputFile("vehicle"))
    p.add_argument("--diagnosis", type=InputFolder("diagnosis folder", "report.json"))
    p.add_argument("--out", type=OutputFile("flight log", (".tlog", ".csv"), option="--out"))
    p.add_argument("--duration", type=Number(float, above=0, at_most=DAY_S, unit="s"))
    p.add_argument("--programme", type=Name("programme", PROGRAMME_NAMES))

Every number has a lower and an upper bound (a physical or practical range: the contract
test holds every Number to that), so 1e308 or a 30-digit integer is one line, not a
traceback twenty calls later. The file rules are rov_hil.cli.paths's.
"""

from __future__ import annotations

import argparse
import difflib
import math
import re
from pathlib import Path

from rov_hil.cli.paths import InputPath, OutputPath, check_input
from rov_hil.errors import UserError

# Practical ranges shared by several commands.
DAY_S = 86_400.0
WEEK_S = 7 * DAY_S
SEED_MAX = 2**32 - 1  # numpy's and the firmware's seeds are 32-bit
BAUD_RATES = (300, 4_000_000)  # what a UART and Linux's termios carry
SPEED_MAX = 100.0  # emulated time faster than real time: what the emulators keep up with
WORKERS_MAX = 256  # processes of a local pool or Dask cluster


class InputFile:
    """argparse type of an input file: check_input at parse time; the value is an InputPath."""

    def __init__(self, kind: str, suffixes: tuple[str, ...] = ()) -> None:
        self.kind = kind
        self.suffixes = suffixes
        self.__name__ = kind  # argparse names the type in its messages

    def __call__(self, text: str) -> InputPath:
        try:
            p = check_input(text, kind=self.kind)
        except UserError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        out = InputPath(p)
        out.kind = self.kind
        return out

    def __repr__(self) -> str:
        return f"InputFile({self.kind!r})"


class InputFolder(InputFile):
    """argparse type of an input folder that holds a named file (a diagnosis folder and its
    report.json): the folder exists, is a folder, and the file in it is readable and not empty."""

    def __init__(self, kind: str, holds: str) -> None:
        super().__init__(kind)
        self.holds = holds

    def __call__(self, text: str) -> InputPath:
        p = Path(text)
        if text == "":
            raise argparse.ArgumentTypeError(f"an empty name is not a {self.kind}")
        if not p.exists():
            raise argparse.ArgumentTypeError(f"{p}: no such {self.kind}")
        if not p.is_dir():
            raise argparse.ArgumentTypeError(f"{p}: is a file, not a {self.kind} (a folder holding {self.holds})")
        try:
            check_input(p / self.holds, kind=f"{self.kind}'s {self.holds}")
        except UserError as exc:
            raise argparse.ArgumentTypeError(f"{p}: not a {self.kind} ({exc})") from None
        out = InputPath(p)
        out.kind = self.kind
        return out

    def __repr__(self) -> str:
        return f"InputFolder({self.kind!r}, {self.holds!r})"


class OutputFile:
    """argparse type of an output: the suffix at parse time, the rest in check_outputs.

    replaces: overwriting an existing file is the command's job (an EEPROM image it keeps).
    is_dir: the output is a folder the command writes its files in; holds: their names (glob
    patterns, 'name/' for a folder), or a function of the config giving them. stdout: '-'
    writes to standard output.
    """

    def __init__(self, kind: str, suffixes: tuple[str, ...] = (), *, replaces: bool = False,
                 is_dir: bool = False, holds=(), option: str = "", stdout: bool = False) -> None:
        self.kind = kind
        self.suffixes = suffixes
        self.replaces = replaces
        self.makes_folder = is_dir
        self.holds = holds
        self.option = option
        self.stdout = stdout  # '-' means standard output
        self.__name__ = kind

    def __call__(self, text: str) -> OutputPath | str:
        if text == "":
            raise argparse.ArgumentTypeError("an empty name")
        if self.stdout and text == "-":
            return text
        out = OutputPath(text)
        if self.suffixes and out.suffix.lower() not in self.suffixes:
            raise argparse.ArgumentTypeError(f"{text}: must end in {' or '.join(self.suffixes)}")
        out.kind, out.replaces, out.makes_folder, out.option = self.kind, self.replaces, self.makes_folder, self.option
        out.holds = self.holds
        return out

    def __repr__(self) -> str:
        return f"OutputFile({self.kind!r})"


class Number:
    """argparse type of a bounded number: Number(float, above=0, at_most=60), Number(int, at_least=1, ...).

    Non-finite values are refused too. The bounds are attributes, so the contract test can
    draw values outside them."""

    def __init__(self, kind=float, *, above: float | None = None, at_least: float | None = None,
                 at_most: float | None = None, unit: str = "") -> None:
        self.kind = kind
        self.above, self.at_least, self.at_most = above, at_least, at_most
        self.unit = unit
        self.__name__ = "whole number" if kind is int else "number"

    def rule(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        parts = []
        if self.above is not None:
            parts.append(f"more than {_shown(self.above)}{u}")
        if self.at_least is not None:
            parts.append(f"at least {_shown(self.at_least)}{u}")
        if self.at_most is not None:
            parts.append(f"at most {_shown(self.at_most)}{u}")
        return " and ".join(parts) if parts else "a number"

    def __call__(self, text: str):
        try:
            value = self.kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {self.__name__}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        ok = ((self.above is None or value > self.above) and (self.at_least is None or value >= self.at_least)
              and (self.at_most is None or value <= self.at_most))
        if not ok:
            shown = text if len(text) <= 24 else f"{text[:10]}...({len(text)} characters)"
            raise argparse.ArgumentTypeError(f"must be {self.rule()}, got {shown}")
        return value

    def __repr__(self) -> str:
        return f"Number({self.kind.__name__}, {self.rule()})"


def _shown(bound: float) -> str:
    """A bound as people write it: 86,400 and 4,294,967,295, 0.5 and 1e-06."""
    return f"{int(bound):,}" if float(bound).is_integer() and abs(bound) < 1e15 else f"{bound:g}"


def seed_option(help_text: str) -> dict:
    """add_argument's keywords of a --seed: a whole number in numpy's 32-bit range."""
    return {"type": Number(int, at_least=0, at_most=SEED_MAX), "help": help_text}


class Name:
    """argparse type of a name from a fixed set (a programme, a manoeuvre, a script):
    'unknown programme 'loop'; choose one of: ...' with a did-you-mean when one is close."""

    def __init__(self, what: str, names) -> None:
        self.what = what
        self.names = tuple(names)
        self.__name__ = what

    def __call__(self, text: str) -> str:
        if text in self.names:
            return text
        close = difflib.get_close_matches(text, self.names, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise argparse.ArgumentTypeError(f"unknown {self.what} '{text}'{hint}; choose one of: {', '.join(self.names)}")

    def __repr__(self) -> str:
        return f"Name({self.what!r})"


# What argparse takes for a negative number rather than an option: its own -1 and -.5, and
# also -1e3, -1.5e-2, -inf and -nan, so that `--origin -1e3 0` reaches the type (and its range).
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


def one_line_errors(parser: argparse.ArgumentParser) -> None:
    """argparse's usage + error as one line, `PROG: message (see PROG --help)`, exit 2, for
    the parser and every sub-parser under it (and negative numbers read as numbers)."""

    def install(p: argparse.ArgumentParser) -> None:
        def error(message: str, _p=p):
            _p.exit(2, f"{_p.prog}: {message} (see {_p.prog} --help)\n")

        p.error = error  # type: ignore[method-assign]
        p._negative_number_matcher = NEGATIVE_NUMBER
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    install(sub)

    install(parser)
