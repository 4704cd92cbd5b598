"""The file rules every command keeps, checked one way before any work starts.

Inputs (check_input, run by the InputFile argument type): the file exists, is a file, can be
read and is not empty. What is inside is the reader's business (the .tlog reader says "not a
flight log"); this says only what the file system says.

Outputs (check_output, run by rov_hil.cli.main on every OutputPath of a command's config,
and by a command for the names it makes itself), the one rule for every output:

- the folder it goes in exists and is a folder (a mistyped /nonexistent/dir/ is never
  created), a file can be made there (probed by making one: as root, permission bits say
  nothing; a read-only mount does), and it is not inside the installed package;
- it never replaces one of the command's inputs, --force or not; a folder output never
  holds an input under a name the command writes there;
- it never replaces anything but a regular file: a device, FIFO, socket or directory is
  refused, --force or not (rov_hil.files refuses the same when it writes);
- an existing file is replaced only where that is the command's documented job
  (OutputFile(replaces=True)) or with --force; a folder that already holds the command's
  files (OutputFile(holds=...)) is written into only with --force, or --resume where the
  command has it; a default name that exists moves to the next free one (free_name) and
  the command says so.

The writes themselves are atomic (rov_hil.files): a failed or refused run leaves nothing.
Every OS error becomes one line naming the path and the reason (os_error_text).
"""

from __future__ import annotations

import dataclasses
import errno
import fnmatch
import importlib.util
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from rov_hil.errors import UserError
from rov_hil.files import refuse_unless_regular, what_is

# The packages whose files a command must never write (rov_hil/vehicles/amc_rov_iv.toml above all).
PACKAGES = ("rov_hil",)

_PathBase = type(Path())


class InputPath(_PathBase):
    """A path checked as an input file (rov_hil.cli.options.InputFile); `kind` says what it holds."""

    kind = "file"


class OutputPath(_PathBase):
    """A path accepted as an output (rov_hil.cli.options.OutputFile); main runs check_output on it.

    holds: for a folder output, the names (glob patterns; a trailing '/' for a folder) the
    command writes in it, or a function of the command's config giving them."""

    kind = "file"
    option = ""
    replaces = False
    makes_folder = False  # not `is_dir`: that would shadow Path.is_dir()
    holds: tuple[str, ...] | object = ()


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


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        return False
    return a.resolve() == b.resolve()


def _inputs_inside(folder: Path, inputs, holds) -> str | None:
    """The first input that lies in folder under a name the command writes there."""
    root = folder.resolve()
    for other in inputs:
        resolved = Path(other).resolve()
        if root not in resolved.parents:
            continue
        first = resolved.relative_to(root).parts[0]
        if any(fnmatch.fnmatchcase(first, pattern.rstrip("/")) for pattern in holds):
            return str(other)
    return None


def _held(folder: Path, holds) -> list[Path]:
    """What of the command's own files folder holds already; refuses any that is not what the
    command would write (a regular file, or a folder for a 'name/' pattern)."""
    found = []
    for pattern in holds:
        for p in sorted(folder.glob(pattern.rstrip("/"))):
            if not (pattern.endswith("/") and p.is_dir() and not p.is_symlink()):
                refuse_unless_regular(p)
            found.append(p)
    return found


def check_output(path: str | os.PathLike, *, option: str = "", inputs=(), force: bool = False,
                 resume: bool | None = None, replaces: bool = False, is_dir: bool = False,
                 holds=(), suffixes: tuple[str, ...] = (), kind: str = "file") -> Path:
    """Refuse, in one line, an output that cannot or must not be written; return it as a Path.

    option names the argument in the message ('--out'); inputs are the command's input paths;
    force: --force given; resume: --resume given (None: the command has no --resume);
    replaces: overwriting an existing file is the command's documented job; is_dir: the output
    is a folder the command writes its files in (holds: their names, see OutputPath); kind:
    what the output is ('diagnosis folder'), for the messages.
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
        if other is not None and _same_file(p, Path(other)):
            raise UserError(f"{label}: is the input {other}; an output never replaces an input, --force or not")
    if is_dir:
        inside = _inputs_inside(p, [i for i in inputs if i is not None], holds)
        if inside is not None:
            raise UserError(f"{label}: would replace the input {inside} (a file the command writes there); "
                            "an output never replaces an input, --force or not")
    if not (p.exists() or p.is_symlink()):
        _probe_folder(parent, label)
        return p
    if is_dir:
        if not p.is_dir():
            raise UserError(f"{label}: is {what_is(p) or 'a file'}, not a folder")
        found = _held(p, holds)
        if found and not (force or resume):
            names = ", ".join(f.name for f in found[:3]) + (", ..." if len(found) > 3 else "")
            again = ("--resume to continue it, --force to start it anew" if resume is not None
                     else "--force to replace it")
            raise UserError(f"{label}: already holds an earlier {kind.removesuffix(' folder')} ({names}); {again}, "
                            "or choose another folder")
        _probe_folder(p, label)
        return p
    refuse_unless_regular(p, label)
    if not (replaces or force):
        raise UserError(f"{label}: already exists; choose another name, or --force to replace it")
    _probe_folder(parent, label)
    if not os.access(p, os.W_OK):
        raise UserError(f"{label}: cannot replace it (permission denied)")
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


def _flat(values):
    for v in values:
        yield from (v if isinstance(v, (list, tuple)) else [v])


def check_outputs(config) -> None:
    """check_output on every OutputPath of a command's config, against every input in it (and
    no two outputs one file)."""
    values = list(_flat(getattr(config, f.name) for f in dataclasses.fields(config)))
    inputs = [v for v in values if isinstance(v, InputPath)]
    force = bool(getattr(config, "force", False))
    resume = getattr(config, "resume", None)
    outputs = [v for v in values if isinstance(v, OutputPath)]
    for i, v in enumerate(outputs):
        for other in outputs[:i]:
            if _same_file(v, other):
                raise UserError(f"{other.option or other} and {v.option or v} are the same file, {v}: "
                                "each output needs its own")
    for v in values:
        if isinstance(v, OutputPath):
            holds = v.holds(config) if callable(v.holds) else v.holds
            check_output(v, option=v.option, inputs=inputs, force=force, resume=resume, replaces=v.replaces,
                         is_dir=v.makes_folder, holds=holds, kind=v.kind)
