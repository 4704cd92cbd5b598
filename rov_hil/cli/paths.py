"""File arguments of every command, checked one way before any work starts.

A command declares each file argument with a type from here, so that argparse checks it and
the CLI contract test (tests/test_cli_contract.py) knows what it is:

    p.add_argument("--vehicle", type=InputFile("vehicle"))
    p.add_argument("--diagnosis", type=InputFolder("diagnosis folder", "report.json"))
    p.add_argument("--out", type=OutputFile("flight log", (".tlog", ".csv")))
    p.add_argument("--duration", type=Number(float, above=0))

Inputs: the file exists, is a file, can be read and is not empty. What is inside is the
reader's business (the .tlog reader says "not a flight log"); this says only what the file
system says.

Outputs (check_output, run by hil.cli.main on every OutputPath after parsing, and by a
command for the names it makes itself): the folder exists and is a folder (a mistyped
/nonexistent/dir/ is never created), a file can be made there (probed by creating one and
removing it: as root, permission bits say nothing, a read-only mount does), the path is not
a directory, not one of the command's inputs and not inside the installed package (with an
editable install that is the source tree). An existing output is replaced only where that is
the command's documented job (OutputFile(replaces=True)) or with --force; a default name that
exists moves to the next free one (free_name) and the command says so.

Every OS error becomes one line naming the path and the reason (os_error_text).
"""

from __future__ import annotations

import argparse
import errno
import importlib.util
import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from rov_hil.errors import UserError

# The packages whose files a command must never write (rov_hil/vehicles/amc_rov_iv.toml above all).
PACKAGES = ("rov_hil",)

_PathBase = type(Path())


class InputPath(_PathBase):
    """A path argparse checked as an input file (InputFile); `kind` says what it should hold."""

    kind = "file"


class OutputPath(_PathBase):
    """A path argparse accepted as an output (OutputFile); hil.cli.main runs check_output on it."""

    kind = "file"
    option = ""
    replaces = False
    makes_folder = False  # not `is_dir`: that would shadow Path.is_dir()


def os_error_text(path: str | os.PathLike | None, exc: OSError) -> str:
    """One line for an OS error: 'PATH: permission denied' (the path the error is about)."""
    where = exc.filename if exc.filename is not None else path
    reason = (exc.strerror or str(exc)).rstrip(".")
    reason = reason[:1].lower() + reason[1:]
    if exc.errno == errno.EROFS:
        reason = "read-only file system"
    return f"{where}: {reason}" if where is not None else reason


@contextmanager
def os_errors(path: str | os.PathLike | None = None, doing: str = ""):
    """Turn any OSError inside the block into a one-line UserError naming the path."""
    try:
        yield
    except UserError:
        raise
    except OSError as exc:
        text = os_error_text(path, exc)
        raise UserError(f"{text} ({doing})" if doing else text) from None


def package_dirs() -> list[Path]:
    """Resolved folders of the installed packages (none of their files is an output)."""
    out = []
    for name in PACKAGES:
        spec = importlib.util.find_spec(name)
        for loc in (spec.submodule_search_locations or []) if spec is not None else []:
            out.append(Path(loc).resolve())
    return out


def _inside_package(path: Path) -> Path | None:
    resolved = path.resolve()
    for folder in package_dirs():
        if resolved == folder or folder in resolved.parents:
            return folder
    return None


def check_input(path: str | os.PathLike, *, kind: str = "file", allow_empty: bool = False) -> Path:
    """The input file as a Path; a one-line UserError when it is missing, a folder, unreadable or empty."""
    p = Path(path)
    if str(path) == "":
        raise UserError(f"an empty name is not a {kind}")
    if not p.exists():
        raise UserError(f"{p}: no such {kind} file")
    if p.is_dir():
        raise UserError(f"{p}: is a directory, not a {kind}")
    if not p.is_file():
        raise UserError(f"{p}: not a regular file (a {kind} is read from a file)")
    try:
        with open(p, "rb") as fh:
            first = fh.read(1)
    except OSError as exc:
        raise UserError(f"{os_error_text(p, exc)} (cannot read the {kind})") from None
    if not first and not allow_empty:
        raise UserError(f"{p}: empty file, not a {kind}")
    return p


def flight_log_problem(path: str | os.PathLike) -> str | None:
    """Why a file is not a flight log (no MAVLink record at all), or None. A log torn or
    damaged after its first record is still one: its reader replays up to the damage."""
    from rov_hil.link.tlog import read_tlog

    p = Path(path)
    if next(read_tlog(p), None) is None:
        return f"{p}: not a flight log (no MAVLink record in its {p.stat().st_size} bytes)"
    return None


def require_flight_log(path: str | os.PathLike) -> Path:
    """The path, or a one-line UserError when the file holds no flight log (flight_log_problem)."""
    problem = flight_log_problem(path)
    if problem is not None:
        raise UserError(problem)
    return Path(path)


def _probe_folder(folder: Path, label: str) -> None:
    """Create and remove a file in folder: the one check that holds for root and read-only mounts."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".hil-probe-")
    except OSError as exc:
        reason = "read-only file system" if exc.errno == errno.EROFS else (exc.strerror or str(exc)).lower()
        raise UserError(f"{label}: cannot write in {folder} ({reason})") from None
    os.close(fd)
    os.unlink(probe)


def check_output(path: str | os.PathLike, *, option: str = "", inputs=(), force: bool = False,
                 replaces: bool = False, is_dir: bool = False, suffixes: tuple[str, ...] = (),
                 kind: str = "file") -> Path:
    """Refuse, in one line, an output that cannot or must not be written; return it as a Path.

    option names the argument in the message ('--out'); inputs are the command's input paths;
    replaces: overwriting an existing file is the command's documented job; force: --force given;
    is_dir: the output is a folder the command creates (its parent is checked).
    """
    p = Path(path)
    label = f"{option} {p}" if option else str(p)
    if str(path) == "":
        raise UserError(f"{option or 'output'}: an empty name")
    if suffixes and p.suffix.lower() not in suffixes:
        raise UserError(f"{label}: {option or 'the output'} must end in {' or '.join(suffixes)}")
    parent = p.parent
    if not parent.exists():
        raise UserError(f"{label}: folder {parent} does not exist (make it first; nothing is created for you)")
    if not parent.is_dir():
        raise UserError(f"{label}: {parent} is a file, not a folder")
    package = _inside_package(p)
    if package is not None:
        raise UserError(f"{label}: inside the installed package {package}; write a copy elsewhere "
                        "(hil vehicle init NAME.toml makes an editable vehicle file)")
    for other in inputs:
        if other is None:
            continue
        try:
            same = Path(other).exists() and p.exists() and os.path.samefile(p, other)
        except OSError:
            same = False
        if same or (not p.exists() and Path(other).resolve() == p.resolve()):
            raise UserError(f"{label}: is the input {other}; the output must be another file")
    if p.exists() or p.is_symlink():
        if p.is_dir() and not is_dir:
            raise UserError(f"{label}: is a directory")
        if is_dir and not p.is_dir():
            raise UserError(f"{label}: is a file, not a folder")
        if not (replaces or force):
            raise UserError(f"{label}: already exists; choose another name, or --force to replace it")
        target = p if p.is_dir() else parent
        if not p.is_dir() and not os.access(p, os.W_OK):
            raise UserError(f"{label}: cannot replace it (permission denied)")
        _probe_folder(target, label)
    else:
        _probe_folder(parent, label)
    return p


def free_name(path: str | os.PathLike) -> Path:
    """path itself if nothing is there, else the first of NAME-2.EXT, NAME-3.EXT, ... that is free."""
    p = Path(path)
    if not (p.exists() or p.is_symlink()):
        return p
    stem, suffix = (p.name, "") if p.is_dir() else (p.stem, p.suffix)
    n = 2
    while True:
        candidate = p.with_name(f"{stem}-{n}{suffix}")
        if not (candidate.exists() or candidate.is_symlink()):
            return candidate
        n += 1


def check_outputs(args: argparse.Namespace) -> None:
    """check_output on every OutputPath of parsed arguments, against every input among them."""
    values = list(vars(args).values())
    flat = []
    for v in values:
        flat.extend(v if isinstance(v, (list, tuple)) else [v])
    inputs = [v for v in flat if isinstance(v, InputPath)]
    force = bool(getattr(args, "force", False))
    for v in flat:
        if isinstance(v, OutputPath):
            check_output(v, option=v.option, inputs=inputs, force=force, replaces=v.replaces, is_dir=v.makes_folder,
                         kind=v.kind)


# --- argparse types ----------------------------------------------------------------------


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

    replaces: overwriting an existing file is the command's job (a vehicle file --write edits).
    is_dir: the output is a folder the command makes. stdout: '-' writes to standard output.
    """

    def __init__(self, kind: str, suffixes: tuple[str, ...] = (), *, replaces: bool = False,
                 is_dir: bool = False, option: str = "", stdout: bool = False) -> None:
        self.kind = kind
        self.suffixes = suffixes
        self.replaces = replaces
        self.makes_folder = is_dir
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
        return out

    def __repr__(self) -> str:
        return f"OutputFile({self.kind!r})"


class Number:
    """argparse type of a bounded number: Number(float, above=0), Number(int, at_least=1), ...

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
            parts.append(f"more than {self.above:g}{u}")
        if self.at_least is not None:
            parts.append(f"at least {self.at_least:g}{u}")
        if self.at_most is not None:
            parts.append(f"at most {self.at_most:g}{u}")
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
            raise argparse.ArgumentTypeError(f"must be {self.rule()}, got {text}")
        return value

    def __repr__(self) -> str:
        return f"Number({self.kind.__name__}, {self.rule()})"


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
        import difflib

        close = difflib.get_close_matches(text, self.names, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise argparse.ArgumentTypeError(f"unknown {self.what} '{text}'{hint}; choose one of: {', '.join(self.names)}")

    def __repr__(self) -> str:
        return f"Name({self.what!r})"


def one_line_errors(parser: argparse.ArgumentParser) -> None:
    """argparse's usage + error as one line, `PROG: message (see PROG --help)`, exit 2, for
    the parser and every sub-parser under it."""

    def install(p: argparse.ArgumentParser) -> None:
        def error(message: str, _p=p):
            _p.exit(2, f"{_p.prog}: {message} (see {_p.prog} --help)\n")

        p.error = error  # type: ignore[method-assign]
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    install(sub)

    install(parser)
