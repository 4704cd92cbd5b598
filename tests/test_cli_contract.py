"""The CLI keeps its word on bad input, every sub-command of it.

Every leaf command is discovered from hil's argparse parser, so a new one is covered without
editing this file. Its arguments are declared with rov_hil.cli.options (InputFile,
OutputFile, Number, Name) and its rules with rov_hil.cli.command.Rule; from those
declarations each command gets a matrix of bad inputs:

- inputs: a missing file, a directory, an empty file, a text file, binary garbage, a
  truncated .tlog;
- outputs: a folder that is a file or does not exist, an unwritable folder, a path inside
  the installed package, an existing file (without --force), a FIFO and a character device
  (with and without --force), each of the command's inputs (with --force), another output;
- folder outputs: a folder already holding each of the command's files (without --force or
  --resume), one of those files a FIFO (with --force), an input lying in the folder under
  one of those names (with --force);
- numbers outside their bounds, 1e308, infinities, NaN and 30-digit integers; unknown names;
- every option given where its rule says it does not apply.

For each: exit status 2, one line on stderr naming what was wrong, no traceback, nothing
created, changed or left behind, no input changed. The matrix runs in-process through
rov_hil.cli.main (the same code path as the `hil` script, argparse included); Hypothesis
draws garbage and numbers; a representative subset runs as real subprocesses of `hil`.
Values inside files (vehicle files, sweep specs, mappings, missions, CSVs):
tests/test_cli_values.py.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from cli_harness import (
    FREE_TEXT,
    LEAF_IDS,
    LEAVES,
    PARSER,
    Invocation,
    action_for,
    assert_refused,
    base_invocation,
    declared,
    given_value,
    hold,
    keep_rules,
    key_of,
    make_valid_files,
    non_regular_files,
    options,
    package_file,
    refused_in,
    run_in_process,
    set_option,
    snapshot,
    suffix_of,
    unset_option,
    unwritable_folder,
    valid_value,
    words_per_value,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rov_hil.cli.main import build_parser
from rov_hil.cli.options import InputFile, Name, Number, OutputFile

HIL = Path(sys.executable).with_name("hil")
TIMEOUT_S = 60


# --- the declarations ----------------------------------------------------------------------


def _file_like(action: argparse.Action) -> bool:
    """An argument that names a file but is not declared through rov_hil.cli.options."""
    if isinstance(action.type, (InputFile, OutputFile)):
        return False
    if action.type is Path:
        return True
    meta = action.metavar if isinstance(action.metavar, str) else ""
    return (any(s in meta.upper() for s in ("TLOG", "CSV", "TOML", "RRD", "PNG", "JSON", "FILE", "DIR", "OUT", "KEY"))
            or action.dest in FILE_DESTS)


FILE_DESTS = {"out", "tlog", "json", "plot", "vehicle", "inputs", "signing_key", "components", "file", "data", "flight"}


def test_every_file_and_number_argument_is_declared():
    """The contract can only test what it can see: file arguments go through rov_hil.cli.options,
    every number has a lower and an upper bound, every free-text option an example."""
    undeclared = [f"hil {' '.join(words)} {a.option_strings or a.dest}"
                  for words, p in LEAVES.items() for a in options(p) if _file_like(a)]
    assert not undeclared, f"file arguments not declared with rov_hil.cli.options: {undeclared}"
    untyped = [f"hil {' '.join(words)} {key_of(a)}" for words, p in LEAVES.items() for a in options(p)
               if a.type in (int, float)]
    assert not untyped, f"numbers without declared bounds (rov_hil.cli.options.Number): {untyped}"
    unbounded = [f"hil {' '.join(words)} {key_of(a)}" for words, p in LEAVES.items() for a in options(p)
                 if isinstance(a.type, Number) and (a.type.at_most is None or (a.type.above, a.type.at_least)
                                                    == (None, None))]
    assert not unbounded, f"numbers without both bounds: {unbounded}"
    free = [f"hil {' '.join(words)} {key_of(a)}" for words, p in LEAVES.items() for a in options(p)
            if a.type is None and a.nargs != 0 and not a.choices and a.dest not in FREE_TEXT]
    assert not free, f"free-text options without an example in tests/cli_harness.FREE_TEXT: {free}"


def test_every_command_is_declared_with_a_frozen_config_and_its_rules():
    import dataclasses

    for words, p in LEAVES.items():
        d = declared(p)
        assert d is not None, f"hil {' '.join(words)} is not declared (rov_hil.cli.command.declare)"
        assert dataclasses.is_dataclass(d.config) and d.config.__dataclass_params__.frozen, d.config
        assert {f.name for f in dataclasses.fields(d.config)} == {a.dest for a in options(p)}


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory) -> dict[str, bytes]:
    return make_valid_files(tmp_path_factory.mktemp("valid"))


# --- the matrix ----------------------------------------------------------------------------

HUGE_INT = 10**30
EXTREME_FLOATS = ("1e308", "-1e308", "1e400", "inf", "-inf", "nan")


def _outside(t: Number) -> list[str]:
    """Values outside a Number's bounds: just outside each, zero and -1 where those are out,
    and the extremes (1e308, infinities, NaN, a 30-digit integer) everywhere."""
    out = []
    for v in (0, -1):
        try:
            t(str(v))
        except argparse.ArgumentTypeError:
            out.append(str(v))
    if t.at_most is not None:
        out.append(str(t.kind(t.at_most) + (1 if t.kind is int else 0.5)))
    out += [str(HUGE_INT), str(-HUGE_INT), *EXTREME_FLOATS]
    return out


def _force(parser, inv: Invocation, root: Path, files) -> Invocation:
    """The invocation with --force (and what --force's rules need), where the command has one."""
    if any(a.dest == "force" for a in options(parser)):
        inv.values["--force"] = []
        keep_rules(inv, parser, "force", root, files)
    return inv


def _holds_patterns(parser, inv: Invocation, t: OutputFile) -> tuple[str, ...]:
    if not callable(t.holds):
        return tuple(t.holds)
    ns = PARSER.parse_args(inv.argv())
    return tuple(t.holds(ns.declared.config_from(ns)))


def _concrete(pattern: str) -> str:
    return pattern.rstrip("/").replace("*", "x")


def bad_cases(words, parser, root: Path, files: dict[str, bytes]):
    """(label, argv, words the error line may name) for one command."""
    base = base_invocation(words, parser, root, files)
    inputs = [a for a in options(parser) if isinstance(a.type, InputFile)]
    (root / "a-folder").mkdir(exist_ok=True)
    (root / "a-file").write_text("a file, not a folder\n")
    for action in options(parser):
        key = key_of(action)
        t = action.type

        def with_value(*value: str, key=key, action=action, inv=None) -> Invocation:
            inv = keep_rules((inv or base).copy(), parser, action.dest, root, files)
            extra = valid_value(action, root, files, 99)[len(value):] if words_per_value(action) > 1 else []
            inv.values[key] = [*value, *extra]
            return inv

        if isinstance(t, InputFile):
            suffix = suffix_of(action)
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
                yield f"{key} {label}", with_value(str(p)).argv(), [p.name, key]
        elif isinstance(t, OutputFile) and not t.makes_folder:
            suffix = suffix_of(action)
            exists = root / f"exists{suffix}"
            exists.write_text("an earlier output: keep me\n")
            cases = {
                "output parent is a file": root / "a-file" / f"out{suffix}",
                "output folder missing": root / "no-such-folder" / f"out{suffix}",
                "output inside the package": package_file(suffix),
            }
            if not t.replaces:
                cases["output exists"] = exists
            locked = unwritable_folder()
            if locked is not None:
                cases["unwritable output"] = locked / f"hil-contract{suffix}"
            for label, p in cases.items():
                yield f"{key} {label}", with_value(str(p)).argv(), [str(p), p.name]
            for kind, p in non_regular_files(root, suffix).items():
                yield f"{key} is {kind}", with_value(str(p)).argv(), [p.name]
                yield f"{key} is {kind}, --force", _force(parser, with_value(str(p)), root, files).argv(), [p.name]
            for inp in inputs:
                same = base.values.get(key_of(inp), [None])[0]
                if same is None:
                    same = valid_value(inp, root, files, 50)[0]
                if not t.suffixes or Path(same).suffix in t.suffixes:
                    inv = with_value(same)
                    inv.values[key_of(inp)] = [same]
                    yield (f"{key} is the input {key_of(inp)}, --force", _force(parser, inv, root, files).argv(),
                           [Path(same).name])
            for other in options(parser):
                if (other is not action and isinstance(other.type, OutputFile) and not other.type.makes_folder
                        and (not other.type.suffixes or suffix in other.type.suffixes)):
                    both = root / f"both{suffix}"
                    inv = with_value(str(both))
                    inv.values[key_of(other)] = [str(both)]
                    yield f"{key} is {key_of(other)} too", keep_rules(inv, parser, other.dest, root, files).argv(), \
                        [both.name]
        elif isinstance(t, OutputFile):  # a folder the command writes its files in
            yield from _folder_cases(parser, root, files, action, with_value, inputs)
            for label, p in {"output parent is a file": root / "a-file" / "out",
                             "output folder missing": root / "no-such-folder" / "out",
                             "output is a file": root / "a-file",
                             "output inside the package": package_file(".dat").parent / "hil-contract"}.items():
                yield f"{key} {label}", with_value(str(p)).argv(), [str(p), p.name]
        elif isinstance(t, Number):
            for bad in _outside(t):
                yield f"{key} {bad}", with_value(bad).argv(), [key if action.option_strings else action.dest]
        elif isinstance(t, Name) or action.choices:
            yield f"{key} unknown name", with_value("no-such-name").argv(), ["no-such-name"]


def _folder_cases(parser, root: Path, files, action, with_value, inputs):
    key = key_of(action)
    patterns = _holds_patterns(parser, with_value(str(root / "probe")), action.type)
    assert patterns, f"{key}: a folder output declares the files it writes (OutputFile(holds=...))"
    for i, pattern in enumerate(patterns):
        name = _concrete(pattern)
        folder = root / f"holds-{i}"
        folder.mkdir(exist_ok=True)
        if pattern.endswith("/"):
            (folder / name).mkdir(exist_ok=True)
            (folder / name / "report.md").write_text("an earlier result: keep me\n")
        else:
            (folder / name).write_text("an earlier result: keep me\n")
        yield f"{key} already holds {pattern}", with_value(str(folder)).argv(), [folder.name]
        if pattern.endswith("/"):
            continue
        fifo_folder = root / f"fifo-{i}"
        fifo_folder.mkdir(exist_ok=True)
        if not (fifo_folder / name).exists():
            os.mkfifo(fifo_folder / name)
        yield (f"{key} holds {pattern} as a FIFO, --force",
               _force(parser, with_value(str(fifo_folder)), root, files).argv(), [name])
        if "*" in pattern:
            continue
        for inp in inputs:
            inside = root / f"inputs-{i}-{inp.dest}"
            inside.mkdir(exist_ok=True)
            (inside / name).write_bytes(files[inp.type.kind])
            inv = with_value(str(inside))
            inv.values[key_of(inp)] = [str(inside / name)]
            yield (f"{key} holds the input {key_of(inp)} as {name}, --force", _force(parser, inv, root, files).argv(),
                   [name])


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


def rule_cases(words, parser, root: Path, files):
    """(label, argv, the option's flag, what the refusal says) for each rule of one command:
    the option given where the rule says it does not apply."""
    d = declared(parser)
    base = base_invocation(words, parser, root, files)
    for n, rule in enumerate(d.rules):
        flag = d.flags[rule.option]
        option = action_for(parser, rule.option)
        says = rule.says.split("{")[0]
        if rule.only_with:
            inv = base.copy()
            for c in rule.only_with:
                dest, is_value, value = c.partition("=")
                if is_value:
                    other = action_for(parser, dest)
                    hold(inv, parser, f"{dest}={given_value(other, parser, root, files, 60 + n, unlike=value)[0]}",
                         root, files)
                else:
                    unset_option(inv, parser, dest, root, files)
            set_option(inv, parser, rule.option, given_value(option, parser, root, files, 70 + n))
            yield f"{flag} without {' or '.join(rule.only_with)}", inv.argv(), flag, says
        for c in rule.not_with:
            inv = base.copy()
            hold(inv, parser, c, root, files)
            set_option(inv, parser, rule.option, given_value(option, parser, root, files, 80 + n))
            yield f"{flag} with {c}", inv.argv(), flag, says


@pytest.mark.parametrize("words", list(LEAVES), ids=LEAF_IDS)
def test_each_option_where_its_rule_says_it_does_not_apply_is_refused(words, workdir, valid_files):
    """One declared rule per command (rov_hil.cli.command.Rule) says where each option applies;
    given anywhere else, the option is refused in one line, before anything is made."""
    parser = LEAVES[words]
    failures = []
    for label, argv, flag, says in rule_cases(words, parser, workdir, valid_files):
        before = snapshot(workdir)
        code, err = run_in_process(argv)
        try:
            assert_refused(argv, workdir, [flag], code, err, before)
            assert says in err, f"hil {' '.join(argv)}: {err.strip()!r} is not the rule's refusal {says!r}"
        except AssertionError as exc:
            failures.append(f"[{label}] {exc}")
    assert not failures, "\n".join(failures)


def test_unknown_command_is_one_line():
    code, err = run_in_process(["no-such-command"])
    assert code == 2 and len(err.strip().splitlines()) == 1 and "no-such-command" in err


@pytest.mark.parametrize("words", list(LEAVES), ids=LEAF_IDS)
def test_an_unknown_option_is_named_by_the_command_it_was_given_to(words):
    code, err = run_in_process([*words, "--no-such-option"])
    prog = "hil " + " ".join(words)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"{prog}: ") and err.strip().endswith(f"(see {prog} --help)"), err


# --- drawn inputs --------------------------------------------------------------------------

INPUT_ACTIONS = [(words, key_of(a)) for words, p in LEAVES.items() for a in options(p)
                 if isinstance(a.type, InputFile)]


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
        action = next(a for a in options(parser) if key_of(a) == key)
        base = keep_rules(base_invocation(words, parser, root, valid_files), parser, action.dest, root, valid_files)
        bad = root / f"garbage{suffix_of(action)}"
        bad.write_bytes(garbage)
        base.values[key] = [str(bad)]
        refused_in(root, base.argv(), [bad.name])
    finally:
        os.chdir(old)


NUMBER_ACTIONS = [(words, key_of(a)) for words, p in LEAVES.items() for a in options(p) if isinstance(a.type, Number)]


def _beyond(t: Number):
    """Hypothesis: numbers outside the bounds, reaching to 1e308 and 30-digit integers."""
    low = t.above if t.above is not None else t.at_least
    if t.kind is int:
        return st.one_of(st.integers(max_value=int(low) - 1), st.integers(min_value=int(t.at_most) + 1),
                         st.integers(min_value=10**18, max_value=10**40), st.integers(min_value=-10**40,
                                                                                       max_value=-10**18))
    return st.one_of(st.floats(max_value=low, exclude_max=t.at_least is not None, allow_nan=False),
                     st.floats(min_value=t.at_most, exclude_min=True), st.sampled_from([1e308, -1e308]))


@pytest.mark.parametrize("words,key", NUMBER_ACTIONS, ids=[f"{' '.join(w)} {k}" for w, k in NUMBER_ACTIONS])
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_numbers_outside_their_bounds_are_refused(words, key, data, tmp_path_factory, valid_files):
    parser = LEAVES[words]
    action = next(a for a in options(parser) if key_of(a) == key)
    t: Number = action.type
    value = data.draw(_beyond(t))
    root = tmp_path_factory.mktemp("numbers")
    old = os.getcwd()
    os.chdir(root)
    try:
        base = keep_rules(base_invocation(words, parser, root, valid_files), parser, action.dest, root, valid_files)
        text = repr(value) if isinstance(value, float) and math.isfinite(value) else str(value)
        base.values[key] = [text] + valid_value(action, root, valid_files, 99)[1:]
        refused_in(root, base.argv(), [key])
    finally:
        os.chdir(old)


# --- the same, as real processes -----------------------------------------------------------


def _subprocess_cases(root: Path, files: dict[str, bytes]):
    (root / "text.tlog").write_text("hello, not a flight log\n")
    (root / "garbage.toml").write_bytes(bytes(range(256)) * 4)
    (root / "a-file").write_text("x\n")
    (root / "vehicle.toml").write_bytes(files["vehicle"])
    (root / "bench.csv").write_bytes(files["bench CSV"])
    os.mkfifo(root / "fifo.json")
    locked = unwritable_folder()
    yield ["replay", "text.tlog"], ["text.tlog"]
    yield ["mission", "show", "garbage.toml"], ["garbage.toml"]
    yield ["keygen", "a-file/rov.key"], ["a-file"]
    yield ["sim", "--programme", "turn", "--out", "no-such-folder/f.tlog"], ["no-such-folder"]
    yield ["sim", "--programme", "turn", "--duration", "1e308", "--out", "f.tlog"], ["--duration"]
    yield ["run", "--sim", "--headless", "--duration", "1", "--vehicle", "garbage.toml"], ["garbage.toml"]
    yield ["run", "--sim", "--headless", "--speed", "1e308"], ["--speed"]
    yield ["identify", "thrust", "text.tlog"], ["text.tlog"]
    yield ["identify", "thrust", "bench.csv", "--json", "fifo.json", "--force"], ["fifo.json"]
    yield ["diagnose", "text.tlog", "--vehicle", "vehicle.toml", "--out", ".", "--force"], ["vehicle.toml"]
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


def test_the_reference_in_docs_cli_md_is_the_parser_s():
    """docs/CLI.md's option lists are generated from the parser (python -m rov_hil.cli.reference)."""
    from rov_hil.cli import reference

    text = reference.DOC.read_text(encoding="utf-8")
    assert reference.MARKER in text
    assert reference.rendered(text) == text, "docs/CLI.md is stale: run python -m rov_hil.cli.reference"
