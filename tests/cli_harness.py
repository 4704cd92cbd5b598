"""What the CLI contract tests share: hil's parser walked, a valid file of each kind a command
reads, invocations built from the declarations (argument types and each command's rules),
`hil` run in-process, and the judgement of a refusal (exit 2, one line naming what was wrong,
no traceback, nothing created, changed or left behind)."""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import os
import signal
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from rov_hil.cli.command import Declared
from rov_hil.cli.main import build_parser, main
from rov_hil.cli.options import InputFile, InputFolder, Name, Number, OutputFile

TIMEOUT_S = 60  # a refused command returns at once; one that starts working instead is a failure

# A valid value of each free-text option (no argument type to draw one from): a new one needs
# its example here (tests/test_cli_contract.py fails until it has one).
FREE_TEXT = {"port": "/dev/hil-contract-no-such-port", "udp_out": "127.0.0.1:14550", "gamepad": "auto",
             "scheduler": "tcp://127.0.0.1:1", "name": "contract", "connect": "tcp:127.0.0.1:1"}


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


def declared(parser: argparse.ArgumentParser) -> Declared:
    return parser.get_default("declared")


def options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]


def key_of(action: argparse.Action) -> str:
    return action.option_strings[0] if action.option_strings else action.dest


def action_for(parser: argparse.ArgumentParser, dest: str) -> argparse.Action:
    return next(a for a in options(parser) if a.dest == dest)


def suffix_of(action: argparse.Action) -> str:
    suffixes = getattr(action.type, "suffixes", ()) or ()
    return suffixes[0] if suffixes else ".dat"


def words_per_value(action: argparse.Action) -> int:
    return action.nargs if isinstance(action.nargs, int) else 1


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


def make_valid_files(folder: Path) -> dict[str, bytes]:
    """The bytes of one valid file of each kind a command reads."""
    from importlib import resources

    from rov_hil.control.mission import dump_mission, lawnmower
    from rov_hil.link.signing import KEY_BYTES
    from rov_hil.model.vehicle import default_vehicle_path

    with quiet():
        assert main(["sim", "--programme", "turn", "--duration", "2", "--no-noise", "--out",
                     str(folder / "f.tlog")]) == 0
    return {
        "flight log": (folder / "f.tlog").read_bytes(),
        "vehicle": default_vehicle_path().read_bytes(),
        "mission": dump_mission(lawnmower(lanes=2, lane_length_m=4.0, lane_spacing_m=2.0, depth_m=1.0,
                                          speed_m_s=0.4)).encode(),
        "signing key": os.urandom(KEY_BYTES).hex().encode() + b"\n",
        "bench CSV": BENCH_CSV.encode(),
        "tank CSV": TANK_CSV.encode(),
        "components CSV": COMPONENTS_CSV.encode(),
        "campaign spec": CAMPAIGN_SPEC.encode(),
        "gamepad mapping": (resources.files("rov_hil.console.gamepad") / "default.toml").read_bytes(),
        "parameter file": b"# hil tune\nHDG_KP 5.5\nRELAY_CYCLE_S 1.5\n",
    }


# --- invocations ---------------------------------------------------------------------------


@dataclass
class Invocation:
    words: tuple[str, ...]
    values: dict[str, list[str]]  # option string (or positional dest) -> its words
    positionals: list[str] = field(default_factory=list)  # dests, in order

    def argv(self) -> list[str]:
        out = list(self.words)
        for dest in self.positionals:
            out += self.values[dest]
        for key, words in self.values.items():
            if key not in self.positionals:
                out += [key, *words]
        return out

    def copy(self) -> Invocation:
        return Invocation(self.words, {k: list(v) for k, v in self.values.items()}, list(self.positionals))


def valid_value(action: argparse.Action, root: Path, files: dict[str, bytes], n: int) -> list[str]:
    """Words of a valid value of the argument (a file made under root where it is an input)."""
    t = action.type
    if action.nargs == 0:
        return []
    if isinstance(t, InputFolder):
        folder = root / f"input-{n}"
        folder.mkdir(exist_ok=True)
        (folder / t.holds).write_text("{}\n")
        return [str(folder)]
    if isinstance(t, InputFile):
        if t.kind not in files:
            pytest.fail(f"no valid {t.kind!r} file in this test: add one to make_valid_files()")
        p = root / f"input-{n}{suffix_of(action)}"
        p.write_bytes(files[t.kind])
        return [str(p)]
    if isinstance(t, OutputFile):
        return [str(root / (f"output-{n}" + ("" if t.makes_folder else suffix_of(action))))]
    if action.choices:
        return [str(next(iter(action.choices)))]
    if isinstance(t, Name):
        return [t.names[0]]
    if isinstance(t, Number):
        low = t.at_least if t.at_least is not None else t.above + (1 if t.kind is int else 0.5)
        return [str(t.kind(low))] * words_per_value(action)
    if action.dest not in FREE_TEXT:
        pytest.fail(f"no example of free-text option {key_of(action)} in tests/cli_harness.FREE_TEXT")
    return [FREE_TEXT[action.dest]]


def given_value(action: argparse.Action, parser, root: Path, files, n: int, unlike: str | None = None) -> list[str]:
    """A valid value that counts as given (not the default, not an inert value; not `unlike`)."""
    t = action.type
    names = list(action.choices or (t.names if isinstance(t, Name) else ()))
    rules = [r for r in declared(parser).rules if r.option == action.dest]
    inert = {str(v) for r in rules for v in r.inert}
    if names:
        return [next(str(v) for v in names if str(v) != unlike and str(v) not in inert and v != action.default)]
    if isinstance(t, Number) and t.kind(valid_value(action, root, files, n)[0]) == action.default:
        return [str(t.kind(t.at_most))] * words_per_value(action)
    return valid_value(action, root, files, n)


def base_invocation(words, parser, root: Path, files) -> Invocation:
    """The command with every required argument given a valid value (and its main output)."""
    values: dict[str, list[str]] = {}
    positionals = []
    for group in parser._mutually_exclusive_groups:
        if group.required:
            flag = next((a for a in group._group_actions if a.nargs == 0), group._group_actions[0])
            values[key_of(flag)] = valid_value(flag, root, files, len(values))
    for action in options(parser):
        if not action.option_strings:
            positionals.append(action.dest)
            values[action.dest] = valid_value(action, root, files, len(values))
        elif action.required or (action.dest == "out" and isinstance(action.type, OutputFile)):
            # The main output (--out) too when optional: most commands need one to do anything.
            values[key_of(action)] = valid_value(action, root, files, len(values))
    return Invocation(tuple(words), values, positionals)


def set_option(inv: Invocation, parser, dest: str, words: list[str]) -> None:
    """Give the option these words, dropping the members of its mutually exclusive group."""
    action = action_for(parser, dest)
    for group in parser._mutually_exclusive_groups:
        if action in group._group_actions:
            for other in group._group_actions:
                inv.values.pop(key_of(other), None)
    inv.values[key_of(action)] = words


def unset_option(inv: Invocation, parser, dest: str, root: Path, files) -> None:
    """Leave the option out; a member of a required group hands over to another member."""
    action = action_for(parser, dest)
    inv.values.pop(key_of(action), None)
    for group in parser._mutually_exclusive_groups:
        if group.required and action in group._group_actions and not any(
                key_of(a) in inv.values for a in group._group_actions):
            other = next(a for a in group._group_actions if a is not action)
            inv.values[key_of(other)] = valid_value(other, root, files, 98)


def hold(inv: Invocation, parser, condition: str, root: Path, files) -> None:
    """Make a rule's condition ('sim', 'manoeuvre=survey') hold in the invocation."""
    dest, is_value, value = condition.partition("=")
    action = action_for(parser, dest)
    set_option(inv, parser, dest, [value] if is_value else given_value(action, parser, root, files, 97))


def keep_rules(inv: Invocation, parser, dest: str, root: Path, files) -> Invocation:
    """The invocation with what the rules of option `dest` need, so that it is valid with it."""
    d = declared(parser)
    for rule in d.rules:
        if rule.option == dest and rule.only_with:
            if not any(_holds(inv, parser, c) for c in rule.only_with):
                hold(inv, parser, rule.only_with[0], root, files)
        if rule.option == dest:
            for c in rule.not_with:
                if _holds(inv, parser, c):
                    unset_option(inv, parser, c.partition("=")[0], root, files)
    return inv


def _holds(inv: Invocation, parser, condition: str) -> bool:
    dest, is_value, value = condition.partition("=")
    words = inv.values.get(key_of(action_for(parser, dest)))
    return words is not None and (not is_value or words == [value])


# --- running and judging -----------------------------------------------------------------


class Hung(Exception):
    pass


@contextlib.contextmanager
def quiet():
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        yield


def run_in_process(argv: list[str]) -> tuple[int | str, str]:
    """rov_hil.cli.main(argv) as the `hil` script runs it: (exit status, stderr)."""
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
    """Every file and folder under root: a digest of a regular file's bytes, the kind of
    anything else (a FIFO is never read: that would wait for a writer)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[os.path.relpath(os.path.join(dirpath, name), root) + "/"] = "dir"
        for name in filenames:
            p = os.path.join(dirpath, name)
            mode = os.lstat(p).st_mode
            if stat.S_ISREG(mode):
                out[os.path.relpath(p, root)] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
            else:
                out[os.path.relpath(p, root)] = f"mode {stat.S_IFMT(mode):o}"
    return out


def assert_refused(argv: list[str], root: Path, names: list[str], code, stderr: str, before: dict) -> None:
    cmd = "hil " + " ".join(argv)
    assert "Traceback" not in stderr, f"{cmd}: traceback\n{stderr}"
    assert code == 2, f"{cmd}: exit {code!r}, want 2; stderr: {stderr!r}"
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, f"{cmd}: want one line on stderr, got {lines!r}"
    if (argv[0],) in LEAVES or any(words[0] == argv[0] for words in LEAVES):
        assert lines[0].startswith(f"hil {argv[0]}"), f"{cmd}: {lines[0]!r} does not name the command"
    assert any(n in lines[0] for n in names), f"{cmd}: {lines[0]!r} names none of {names}"
    after = snapshot(root)
    assert after == before, f"{cmd}: files changed: " + ", ".join(
        sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k)))


def refused_in(root: Path, argv: list[str], names: list[str]) -> None:
    """Run argv in-process from root and assert it is refused leaving root as it was."""
    before = snapshot(root)
    code, err = run_in_process(argv)
    assert_refused(argv, root, names, code, err, before)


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


def non_regular_files(root: Path, suffix: str) -> dict[str, Path]:
    """A FIFO and (as root) a copy of the character device /dev/full, made under root."""
    out = {}
    fifo = root / f"a-fifo{suffix}"
    if not fifo.exists():
        os.mkfifo(fifo)
    out["a FIFO"] = fifo
    device = root / f"a-device{suffix}"
    if not device.exists():
        try:
            os.mknod(device, stat.S_IFCHR | 0o600, os.makedev(1, 7))  # /dev/full's numbers; /dev is never touched
        except PermissionError:
            return out
    out["a character device"] = device
    return out
