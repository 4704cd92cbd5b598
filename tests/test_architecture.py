"""The house rules, checked on the source itself: which room may import which.

A room is a package (or a top-level module) of the project. ROOMS says, for each, the rooms
its modules may import; an import of any other room of the project fails the test, with
the file and the arrow that is wrong. docs/ARCHITECTURE.md draws the same rules.
"""

from __future__ import annotations

import ast
import re
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PURE = {"rov_hil.core", "rov_hil.law"}
# The one-line errors and the atomic writer: every room may raise the one and write through the other.
BASE = {"rov_hil.errors", "rov_hil.files"}
RECORDS = PURE | BASE | {"rov_hil.telemetry"}
LIBRARY = RECORDS | {"rov_hil.progress", "rov_hil.model", "rov_hil.control", "rov_hil.link", "rov_hil.sim"}

# room -> the rooms it may import (its own room is always allowed). Three layers: the CLI on
# top; the console and the two emulators under it; the library (everything else) at the bottom.
ROOMS: dict[str, set[str]] = {
    # the library
    "rov_hil.core": set(),  # pure maths: nothing of the project
    "rov_hil.law": {"rov_hil.core"},  # the onboard law, written once: every runner flies it
    "rov_hil.telemetry": PURE,  # the typed records every room speaks
    "rov_hil.errors": set(),
    "rov_hil.files": {"rov_hil.errors"},
    "rov_hil.progress": set(),
    "rov_hil.model": PURE | BASE,  # physics knows nothing of links, UIs or records
    "rov_hil.control": RECORDS,  # onboard control works on measurements (records), not the model
    "rov_hil.identify": RECORDS | {"rov_hil.model"},
    "rov_hil.link": RECORDS | {"rov_hil.control.mission"},  # the wire; missions travel on it
    "rov_hil.sim": RECORDS | {"rov_hil.progress", "rov_hil.model", "rov_hil.control", "rov_hil.link"},
    # the Rerun recording: what the console and the diagnosis both write
    "rov_hil.recording": RECORDS | {"rov_hil.link", "rov_hil.model.vehicle"},
    "rov_hil.diagnose": LIBRARY - {"rov_hil.control"} | {"rov_hil.recording"},
    "rov_hil.campaign": LIBRARY | {"rov_hil.diagnose"},
    # the tuner: flights on the campaign engine, parameters from the vehicle's own table
    "rov_hil.tune": LIBRARY | {"rov_hil.campaign", "rov_hil.firmware_sim.board_params", "rov_hil.firmware_sim.params"},
    # the console and the emulators
    "rov_hil.firmware_sim": RECORDS | {"rov_hil.model", "rov_hil.control", "rov_hil.link", "rov_hil.sim"},
    "rov_hil.simboard": LIBRARY - {"rov_hil.control"},
    # the console and the recorder consume telemetry; the vehicle FILE gives static geometry
    "rov_hil.console": RECORDS | {"rov_hil.link", "rov_hil.model.vehicle", "rov_hil.recording"},
    # the commands wire the rooms together
    "rov_hil.cli": {"*"},
}

# only these may import the third-party I/O and UI libraries. The link wraps each of its two in
# one module of its own (the codec knows no port, the port no MAVLink): LINK_WRAPPERS.
LINK_WRAPPERS = {"pymavlink": "rov_hil.link.frame_codec", "serial": "rov_hil.link.serial_port"}
THIRD_PARTY = {
    "pymavlink": {LINK_WRAPPERS["pymavlink"]},
    "serial": {LINK_WRAPPERS["serial"]},
    "textual": {"rov_hil.console"},
    "rerun": {"rov_hil.recording"},
    "evdev": {"rov_hil.console.gamepad.device"},  # optional: the console runs without it
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _room_of(module: str) -> str | None:
    best = None
    for room in ROOMS:
        if module == room or module.startswith(room + "."):
            if best is None or len(room) > len(best):
                best = room
    return best


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _sources():
    yield from sorted((ROOT / "rov_hil").rglob("*.py"))


def _project(module: str) -> bool:
    return module.split(".")[0] == "rov_hil"


def _allowed(target: str, allowed: set[str]) -> bool:
    return "*" in allowed or any(target == a or target.startswith(a + ".") for a in allowed)


SOURCES = list(_sources())


def test_every_module_belongs_to_a_room():
    homeless = [_module_name(p) for p in SOURCES if _room_of(_module_name(p)) is None
                and _module_name(p) not in ("rov_hil",)]
    assert not homeless, f"modules outside every room of ROOMS: {homeless}"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_imports_follow_the_room_rules(path):
    module = _module_name(path)
    room = _room_of(module)
    if room is None:
        return
    wrong = []
    for target in _imports(path):
        if not _project(target) or target == "rov_hil":
            continue
        if _room_of(target) == room or target.startswith(room + "."):
            continue
        if not _allowed(target, ROOMS[room]):
            wrong.append(f"{room} -> {target}")
    assert not wrong, f"{path.relative_to(ROOT)}: arrows the rules forbid: {wrong}"


def test_third_party_io_and_ui_libraries_stay_in_their_rooms():
    wrong = []
    for path in SOURCES:
        module = _module_name(path)
        for target in _imports(path):
            top = target.split(".")[0]
            if top in THIRD_PARTY and not _allowed(module, THIRD_PARTY[top]):
                wrong.append(f"{module} imports {top}")
    assert not wrong, wrong


@pytest.mark.parametrize("library", sorted(LINK_WRAPPERS))
def test_exactly_one_module_wraps_each_of_pymavlink_and_pyserial(library):
    # each library has exactly its one wrapper: not zero (a wrapper that no longer wraps), not two
    users = {_module_name(path) for path in SOURCES if any(m.split(".")[0] == library for m in _imports(path))}
    assert users == {LINK_WRAPPERS[library]}


# Below the CLI nothing sees argparse: the CLI builds one frozen config per command and passes
# keywords down. A program of its own (a package's __main__.py, or a module run as `python -m`,
# with its `if __name__ == "__main__":`) is a command line on top of its room: its main() may
# parse its arguments, and nothing else in it may.
_ARGS_BUS = re.compile(r"\bargparse\b|\bNamespace\b|getattr\(\s*args\b|(?<![\w.])args\.")


def _code_lines(path: Path) -> list[str]:
    """The file's lines with strings and comments blanked (a docstring may name argparse)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    with path.open("rb") as fh:
        for tok in tokenize.tokenize(fh.readline):
            if tok.type in (tokenize.STRING, tokenize.COMMENT):
                (r0, c0), (r1, c1) = tok.start, tok.end
                for r in range(r0, r1 + 1):
                    line = lines[r - 1]
                    lo, hi = (c0 if r == r0 else 0), (c1 if r == r1 else len(line))
                    lines[r - 1] = line[:lo] + " " * (hi - lo) + line[hi:]
    return lines


def _program_lines(path: Path) -> set[int]:
    """The lines where a program parses its own command line: its main() and its imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    guarded = path.name == "__main__.py" or any(
        isinstance(n, ast.If) and "__main__" in ast.unparse(n.test) for n in tree.body)
    if not guarded:
        return set()
    out = {n.lineno for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))}
    for n in tree.body:
        if isinstance(n, ast.FunctionDef) and n.name in ("main", "build_parser"):
            out |= set(range(n.lineno, n.end_lineno + 1))
    return out


def argparse_below_the_cli(path: Path) -> list[str]:
    """'FILE:LINE: code' of each place the module sees argparse or a Namespace outside its own main()."""
    allowed = _program_lines(path)
    return [f"{path.name}:{n}: {line.strip()}" for n, line in enumerate(_code_lines(path), 1)
            if _ARGS_BUS.search(line) and n not in allowed]


def test_nothing_below_the_cli_sees_argparse_or_a_namespace():
    wrong = [f"{p.parent.relative_to(ROOT)}/{w}" for p in SOURCES if _room_of(_module_name(p)) != "rov_hil.cli"
             for w in argparse_below_the_cli(p)]
    assert not wrong, "argparse or its Namespace below the CLI:\n" + "\n".join(wrong)


def test_the_namespace_check_catches_what_it_is_for(tmp_path):
    for line in ("import argparse", "def f(args: argparse.Namespace):", "x = getattr(args, 'no_rrd', False)",
                 "if args.headless:"):
        assert _ARGS_BUS.search(line), line
    for line in ("fn(*args)", "t.args", "fn, *args = job", "return args[-1]"):
        assert not _ARGS_BUS.search(line), line
    library = tmp_path / "library.py"
    library.write_text('"""No argparse here: a docstring may say so."""\n\n\ndef run(args):\n'
                       '    return args.speed  # a Namespace passed down\n\n\ndef main():\n'
                       '    import argparse\n    return argparse.ArgumentParser().parse_args()\n')
    assert [w.split(": ", 1)[0] for w in argparse_below_the_cli(library)] == ["library.py:5", "library.py:9",
                                                                             "library.py:10"]
    library.write_text(library.read_text() + '\n\nif __name__ == "__main__":\n    main()\n')
    assert [w.split(": ", 1)[0] for w in argparse_below_the_cli(library)] == ["library.py:5"]


def test_a_wrong_arrow_is_caught():
    # the rule table itself: the model may not reach the link, the console may not run the model
    assert not _allowed("rov_hil.link.vehicle_link", ROOMS["rov_hil.model"])
    assert not _allowed("rov_hil.model.simulator", ROOMS["rov_hil.console"])
    assert _allowed("rov_hil.model.vehicle", ROOMS["rov_hil.console"])
    assert _allowed("rov_hil.core.attitude", ROOMS["rov_hil.console"])


def test_no_project_file_cites_the_seed_folder():
    """A user of the project never has the folder it was seeded from: docs/ is the reference."""
    bad = []
    for path in ROOT.rglob("*"):
        if path.suffix not in (".py", ".md", ".toml", ".cpp", ".h", ".c", ".tcss") or not path.is_file():
            continue
        if any(part in (".git", ".venv", "build", "node_modules") for part in path.parts):
            continue
        if path == Path(__file__):
            continue
        if ("shared" + "/") in path.read_text(encoding="utf-8", errors="replace"):
            bad.append(path.relative_to(ROOT).as_posix())
    assert not bad, f"files citing the seed folder: {bad}"


def test_the_wheel_installs_one_top_level_package(tmp_path):
    """pip puts exactly one package of ours into site-packages: rov_hil, with its data files."""
    import subprocess
    import sys
    import zipfile

    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    (wheel,) = tmp_path.glob("rov_hil-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"rov_hil"}
    for data in ("rov_hil/vehicles/amc_rov_iv.toml", "rov_hil/console/console.tcss",
                 "rov_hil/console/gamepad/default.toml"):
        assert data in names
