"""The CLI keeps its word on bad input, every sub-command of it.

Every leaf command is discovered from hil's argparse parser, so a new one is covered without
editing this file. Its file arguments are declared with rov_hil.cli.paths (InputFile,
OutputFile, Number); from those declarations each command gets a matrix of bad inputs:
a missing file, a directory, an empty file, a text file, binary garbage, a truncated .tlog,
an unwritable output, an output whose folder is a file or does not exist, an output that is
the input, an output that exists (without --force), an output inside the installed package,
numbers outside their bounds, unknown names. For each: exit status 2, one line on stderr
that names what was wrong, no traceback, no file left behind, no input changed.

The matrix runs in-process through hil.cli.main (the same code path as the `hil` script,
argparse included); a representative subset runs as real subprocesses of the `hil` script.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rov_hil.cli.main import build_parser, main
from rov_hil.cli.paths import InputFile, Name, Number, OutputFile

HIL = Path(sys.executable).with_name("hil")
TIMEOUT_S = 60  # a refused command returns at once; one that starts working instead is a failure


# --- the parser, walked ------------------------------------------------------------------


def leaf_commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(words, parser) of every command that does something: `("mission", "show")`, ..."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
        return
    for action in subs:
        for name, sub in action.choices.items():
            yield from leaf_commands(sub, path + (name,))


PARSER = build_parser()
LEAVES = dict(leaf_commands(PARSER))
LEAF_IDS = [" ".join(words) for words in LEAVES]


def _file_like(action: argparse.Action) -> bool:
    """An argument that names a file but is not declared through rov_hil.cli.paths."""
    if isinstance(action.type, (InputFile, OutputFile)):
        return False
    if action.type is Path:
        return True
    meta = action.metavar if isinstance(action.metavar, str) else ""
    return (any(s in meta.upper() for s in ("TLOG", "CSV", "TOML", "RRD", "PNG", "JSON", "FILE", "DIR", "OUT", "KEY"))
            or action.dest in FILE_DESTS)


FILE_DESTS = {"out", "tlog", "json", "plot", "vehicle", "inputs", "signing_key", "components", "file", "data", "flight"}


def test_every_file_and_number_argument_is_declared():
    """The contract can only test what it can see: file arguments go through rov_hil.cli.paths."""
    undeclared = [f"hil {' '.join(words)} {a.option_strings or a.dest}"
                  for words, p in LEAVES.items() for a in p._actions if _file_like(a)]
    assert not undeclared, f"file arguments not declared with rov_hil.cli.paths: {undeclared}"
    untyped_numbers = [f"hil {' '.join(words)} {a.option_strings}" for words, p in LEAVES.items()
                       for a in p._actions if a.type in (int, float) and a.nargs is None
                       and a.dest not in ("seed", "heading")]
    assert not untyped_numbers, f"numbers without declared bounds (rov_hil.cli.paths.Number): {untyped_numbers}"


# --- valid files of each kind --------------------------------------------------------------

BENCH_CSV = "voltage_V,thrust_N\n" + "".join(f"{v},{0.373 * max(v - 2, 0):.4f}\n" for v in range(3, 13))
TANK_CSV = "axis,speed,force\n" + "".join(f"surge,{s / 10:.2f},{5 * s / 10 + 30 * (s / 10) ** 2:.4f}\n"
                                           for s in range(1, 11))
COMPONENTS_CSV = "component,axis,a_m,b_m\nframe,surge,0.3,0.2\nframe,sway,0.4,0.2\nframe,heave,0.4,0.3\n"
CAMPAIGN_SPEC = """[sweep]
manoeuvre = "survey"
samples = 2

[vary]
"current.east_m_s" = { min = -0.1, max = 0.1 }
"""


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory) -> dict[str, bytes]:
    """The bytes of one valid file of each kind a command reads."""
    from rov_hil.control.mission import dump_mission, lawnmower
    from rov_hil.link.signing import KEY_BYTES
    from rov_hil.model.vehicle import default_vehicle_path

    d = tmp_path_factory.mktemp("valid")
    with _quiet():
        assert main(["sim", "--programme", "turn", "--duration", "2", "--no-noise", "--out", str(d / "f.tlog")]) == 0
    return {
        "flight log": (d / "f.tlog").read_bytes(),
        "vehicle": default_vehicle_path().read_bytes(),
        "mission": dump_mission(lawnmower(lanes=2, lane_length_m=4.0, lane_spacing_m=2.0, depth_m=1.0,
                                          speed_m_s=0.4)).encode(),
        "signing key": os.urandom(KEY_BYTES).hex().encode() + b"\n",
        "bench CSV": BENCH_CSV.encode(),
        "tank CSV": TANK_CSV.encode(),
        "components CSV": COMPONENTS_CSV.encode(),
        "campaign spec": CAMPAIGN_SPEC.encode(),
        "gamepad mapping": gamepad_mapping(),
        "parameter file": b"# hil tune\nHDG_KP 5.5\nRELAY_CYCLE_S 1.5\n",
    }


def gamepad_mapping() -> bytes:
    from importlib import resources

    return (resources.files("rov_hil.console.gamepad") / "default.toml").read_bytes()


# --- building an invocation --------------------------------------------------------------


@dataclass
class Invocation:
    words: tuple[str, ...]
    values: dict[str, list[str]]  # option string (or positional dest) -> its words
    positionals: list[str]  # dests, in order

    def argv(self) -> list[str]:
        out = list(self.words)
        for dest in self.positionals:
            out += self.values[dest]
        for key, words in self.values.items():
            if key not in self.positionals:
                out += [key, *words]
        return out


def _key(action: argparse.Action) -> str:
    return action.option_strings[0] if action.option_strings else action.dest


def _suffix(action: argparse.Action) -> str:
    suffixes = getattr(action.type, "suffixes", ()) or ()
    return suffixes[0] if suffixes else ".dat"


def _valid_value(action: argparse.Action, root: Path, files: dict[str, bytes], n: int) -> list[str]:
    t = action.type
    if isinstance(t, InputFile):
        if t.kind not in files:
            pytest.fail(f"no valid {t.kind!r} file in this test: add one to valid_files()")
        p = root / f"input-{n}{_suffix(action)}"
        p.write_bytes(files[t.kind])
        return [str(p)]
    if isinstance(t, OutputFile):
        return [str(root / (f"output-{n}" + ("" if t.makes_folder else _suffix(action))))]
    if action.choices:
        return [str(next(iter(action.choices)))]
    if isinstance(t, Name):
        return [t.names[0]]
    if isinstance(t, Number):
        low = t.at_least if t.at_least is not None else (t.above + 1 if t.above is not None else 1)
        return [str(t.kind(low))]
    return ["/dev/hil-contract-no-such-port"]  # the one free-text argument a command requires: a port


def base_invocation(words, parser, root: Path, files) -> Invocation:
    """The command with every required argument given a valid value."""
    values: dict[str, list[str]] = {}
    positionals = []
    for group in parser._mutually_exclusive_groups:
        if group.required:
            flag = next((a for a in group._group_actions if a.nargs == 0), group._group_actions[0])
            values[_key(flag)] = [] if flag.nargs == 0 else _valid_value(flag, root, files, len(values))
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        if not action.option_strings:
            positionals.append(action.dest)
            values[action.dest] = _valid_value(action, root, files, len(values))
        elif action.required or (action.dest == "out" and isinstance(action.type, OutputFile)):
            # The main output (--out) too when optional: most commands need one to do anything.
            values[_key(action)] = _valid_value(action, root, files, len(values))
    return Invocation(tuple(words), values, positionals)


# --- running and judging -----------------------------------------------------------------


class Hung(Exception):
    pass


@contextlib.contextmanager
def _quiet():
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        yield


def run_in_process(argv: list[str]) -> tuple[int, str]:
    """hil.cli.main(argv) as the `hil` script runs it: (exit status, stderr)."""
    err = io.StringIO()

    def alarm(signum, frame):
        raise Hung(f"hil {' '.join(argv)} did not refuse within {TIMEOUT_S} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(TIMEOUT_S)
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
            except Hung:
                raise
            except BaseException as exc:
                import traceback

                traceback.print_exc(file=err)
                code = f"raised {type(exc).__name__}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, err.getvalue()


def snapshot(root: Path) -> dict[str, str]:
    """Every file and folder under root with a digest of its bytes."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[os.path.relpath(os.path.join(dirpath, name), root) + "/"] = "dir"
        for name in filenames:
            p = os.path.join(dirpath, name)
            out[os.path.relpath(p, root)] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
    return out


def assert_refused(argv: list[str], root: Path, names: list[str], code, stderr: str, before: dict) -> None:
    cmd = "hil " + " ".join(argv)
    assert "Traceback" not in stderr, f"{cmd}: traceback\n{stderr}"
    assert code == 2, f"{cmd}: exit {code!r}, want 2; stderr: {stderr!r}"
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, f"{cmd}: want one line on stderr, got {lines!r}"
    assert any(n in lines[0] for n in names), f"{cmd}: {lines[0]!r} names none of {names}"
    after = snapshot(root)
    assert after == before, f"{cmd}: files changed: " + ", ".join(
        sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k)))


def unwritable_folder() -> Path | None:
    """A folder nobody can create a file in, root included (sysfs and procfs refuse)."""
    for candidate in ("/sys", "/proc"):
        try:
            fd, probe = tempfile.mkstemp(dir=candidate)
        except OSError:
            return Path(candidate)
        os.close(fd)
        os.unlink(probe)
    return None


def package_file(suffix: str) -> Path:
    from rov_hil.model.vehicle import default_vehicle_path

    packaged = default_vehicle_path()
    return packaged if suffix == ".toml" else packaged.parent / f"hil-contract{suffix}"


# --- the matrix ----------------------------------------------------------------------------


def bad_cases(words, parser, root: Path, files: dict[str, bytes]):
    """(label, argv, words the error line may name) for one command."""
    base = base_invocation(words, parser, root, files)
    inputs = [a for a in parser._actions if isinstance(a.type, InputFile)]
    for action in parser._actions:
        key = _key(action)
        t = action.type

        def with_value(*value: str, key=key, action=action) -> list[str]:
            inv = Invocation(base.words, dict(base.values), list(base.positionals))
            inv.values[key] = list(value)
            if isinstance(action.nargs, int) and action.nargs > 1 and len(value) == 1:
                inv.values[key] = [value[0]] + _valid_value(action, root, files, 99)[1:]
            return inv.argv()

        if isinstance(t, InputFile):
            suffix = _suffix(action)
            (root / "a-folder").mkdir(exist_ok=True)
            cases = {
                "missing file": root / f"no-such{suffix}",
                "directory": root / "a-folder",
                "empty file": root / f"empty{suffix}",
                "text file": root / f"text{suffix}",
                "truncated .tlog": root / f"truncated{suffix}",
            }
            cases["empty file"].write_bytes(b"")
            cases["text file"].write_text(f"this is not a {t.kind}\n\x00\n")
            cases["truncated .tlog"].write_bytes(files["flight log"][:21])
            for label, p in cases.items():
                yield f"{key} {label}", with_value(str(p)), [p.name, key]
        elif isinstance(t, OutputFile):
            suffix = "" if t.makes_folder else _suffix(action)
            (root / "a-file").write_text("a file, not a folder\n")
            exists = root / f"exists{suffix}"
            if t.makes_folder:
                exists.mkdir(exist_ok=True)
                (exists / "keep.txt").write_text("keep me\n")
            else:
                exists.write_text("an earlier output: keep me\n")
            cases = {
                "output parent is a file": root / "a-file" / f"out{suffix}",
                "output folder missing": root / "no-such-folder" / f"out{suffix}",
                "output inside the package": package_file(suffix or ".dat"),
            }
            if not t.replaces:
                cases["output exists"] = exists
            locked = unwritable_folder()
            if locked is not None:
                cases["unwritable output"] = locked / f"hil-contract{suffix}"
            for label, p in cases.items():
                yield f"{key} {label}", with_value(str(p)), [str(p), p.name]
            for inp in inputs:
                same = base.values.get(_key(inp), [None])[0]
                if same and (not t.suffixes or Path(same).suffix in t.suffixes) and not t.makes_folder:
                    yield f"{key} is the input {_key(inp)}", with_value(same), [Path(same).name]
        elif isinstance(t, Number) and action.option_strings:
            for bad in _outside(t):
                yield f"{key} {bad}", with_value(bad), [key]
        elif (isinstance(t, Name) or action.choices) and not isinstance(action, argparse._SubParsersAction):
            yield f"{key} unknown name", with_value("no-such-name"), ["no-such-name"]


def _outside(t: Number) -> list[str]:
    """Values just outside a Number's bounds, and zero and -1 where those are outside."""
    out = []
    for v in (0, -1):
        try:
            t(str(v))
        except argparse.ArgumentTypeError:
            out.append(str(v))
    if t.at_most is not None:
        out.append(str(t.kind(t.at_most) + (1 if t.kind is int else 0.5)))
    return out or [str(t.kind(-1))]


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("words", list(LEAVES), ids=LEAF_IDS)
def test_every_command_refuses_bad_input_in_one_line(words, workdir, valid_files):
    parser = LEAVES[words]
    cases = list(bad_cases(words, parser, workdir, valid_files))
    failures = []
    for label, argv, names in cases:
        before = snapshot(workdir)
        package_before = snapshot(package_file(".toml").parent)
        code, err = run_in_process(argv)
        try:
            assert_refused(argv, workdir, names, code, err, before)
            assert snapshot(package_file(".toml").parent) == package_before, "the package's files changed"
        except AssertionError as exc:
            failures.append(f"[{label}] {exc}")
    assert not failures, "\n".join(failures)


def test_unknown_command_is_one_line():
    code, err = run_in_process(["no-such-command"])
    assert code == 2 and len(err.strip().splitlines()) == 1 and "no-such-command" in err


# --- drawn inputs --------------------------------------------------------------------------

INPUT_ACTIONS = [(words, _key(a)) for words, p in LEAVES.items() for a in p._actions if isinstance(a.type, InputFile)]


@pytest.mark.parametrize("words,key", INPUT_ACTIONS, ids=[f"{' '.join(w)} {k}" for w, k in INPUT_ACTIONS])
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(garbage=st.binary(min_size=33, max_size=3000).filter(lambda b: len(b) != 64))
def test_garbage_in_any_input_file_is_refused(words, key, garbage, tmp_path_factory, valid_files):
    """Whatever bytes a file argument holds (not a valid file of its kind), one line and exit 2."""
    root = tmp_path_factory.mktemp("garbage")
    old = os.getcwd()
    os.chdir(root)
    try:
        parser = LEAVES[words]
        base = base_invocation(words, parser, root, valid_files)
        bad = root / f"garbage{_suffix(next(a for a in parser._actions if _key(a) == key))}"
        bad.write_bytes(garbage)
        base.values[key] = [str(bad)]
        before = snapshot(root)
        code, err = run_in_process(base.argv())
        assert_refused(base.argv(), root, [bad.name], code, err, before)
    finally:
        os.chdir(old)


NUMBER_ACTIONS = [(words, _key(a)) for words, p in LEAVES.items() for a in p._actions
                  if isinstance(a.type, Number) and a.option_strings]


@pytest.mark.parametrize("words,key", NUMBER_ACTIONS, ids=[f"{' '.join(w)} {k}" for w, k in NUMBER_ACTIONS])
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_numbers_outside_their_bounds_are_refused(words, key, data, tmp_path_factory, valid_files):
    parser = LEAVES[words]
    action = next(a for a in parser._actions if _key(a) == key)
    t: Number = action.type
    low = t.above if t.above is not None else t.at_least
    choices = []
    if low is not None:
        below = (st.integers(max_value=int(low) - 1) if t.kind is int
                 else st.floats(max_value=low, exclude_max=t.at_least is not None, allow_nan=False))
        choices.append(below)
    if t.at_most is not None:
        choices.append(
            st.integers(min_value=int(t.at_most) + 1)
            if t.kind is int
            else st.floats(min_value=t.at_most, exclude_min=True, allow_nan=False)
        )
    if not choices:
        return
    value = data.draw(st.one_of(*choices))
    root = tmp_path_factory.mktemp("numbers")
    old = os.getcwd()
    os.chdir(root)
    try:
        base = base_invocation(words, parser, root, valid_files)
        base.values[key] = [repr(value) if isinstance(value, float) else str(value)]
        before = snapshot(root)
        code, err = run_in_process(base.argv())
        assert_refused(base.argv(), root, [key], code, err, before)
    finally:
        os.chdir(old)


# --- the same, as real processes -----------------------------------------------------------


def _subprocess_cases(root: Path, files: dict[str, bytes]):
    (root / "text.tlog").write_text("hello, not a flight log\n")
    (root / "garbage.toml").write_bytes(bytes(range(256)) * 4)
    (root / "a-file").write_text("x\n")
    (root / "vehicle.toml").write_bytes(files["vehicle"])
    locked = unwritable_folder()
    yield ["replay", "text.tlog"], ["text.tlog"]
    yield ["mission", "show", "garbage.toml"], ["garbage.toml"]
    yield ["keygen", "a-file/rov.key"], ["a-file"]
    yield ["sim", "--programme", "turn", "--out", "no-such-folder/f.tlog"], ["no-such-folder"]
    yield ["run", "--sim", "--headless", "--duration", "1", "--vehicle", "garbage.toml"], ["garbage.toml"]
    yield ["identify", "thrust", "text.tlog"], ["text.tlog"]
    yield ["no-such-command"], ["no-such-command"]
    if locked is not None:
        yield ["sim", "--programme", "turn", "--out", f"{locked}/f.tlog"], [f"{locked}/f.tlog"]


def test_representative_refusals_as_real_processes(tmp_path, valid_files):
    """The `hil` script itself: exit 2, one line, no traceback, nothing left behind."""
    failures = []
    for argv, names in _subprocess_cases(tmp_path, valid_files):
        before = snapshot(tmp_path)
        proc = subprocess.run(
            [str(HIL), *argv],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
            env={**os.environ, "RERUN_ANALYTICS": "0"},
        )
        try:
            assert_refused(argv, tmp_path, names, proc.returncode, proc.stderr, before)
        except AssertionError as exc:
            failures.append(str(exc))
    assert not failures, "\n".join(failures)


def test_the_package_survives_the_matrix():
    """No case above may leave a file in the package (a probe or a half-written output)."""
    folder = package_file(".toml").parent
    strays = [p.name for p in folder.iterdir() if p.name.startswith(("hil-contract", ".hil-probe", "."))]
    assert not strays, strays
    shutil.disk_usage(folder)  # the folder is still there and readable


def test_each_command_module_registers_the_command_of_its_own_name():
    # rov_hil.cli.main imports only the named command's module (start-up time), which holds only if
    # module rov_hil.cli.X registers command X and nothing else.
    from rov_hil.cli.main import COMMAND_MODULES

    for module in COMMAND_MODULES:
        parser = build_parser(module.rsplit(".", 1)[1])
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        assert list(sub.choices) == [module.rsplit(".", 1)[1]]
    assert sorted(
        next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    ) == sorted(m.rsplit(".", 1)[1] for m in COMMAND_MODULES)
