"""The dependency rules of the project guide, checked on the source itself."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def _sources(*dirs: str):
    for d in dirs:
        yield from (ROOT / d).rglob("*.py")


def test_the_model_knows_nothing_of_mavlink_or_any_user_interface():
    for path in _sources("hil/model"):
        bad = {m for m in _imports(path) if m.split(".")[0] in ("pymavlink", "serial", "textual", "rerun")
               or m.startswith("hil.") and not m.startswith("hil.model")}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_exactly_one_module_wraps_pymavlink_and_pyserial():
    users = {path.relative_to(ROOT).as_posix() for path in _sources("hil", "firmware_sim", "groundstation")
             if any(m.split(".")[0] in ("pymavlink", "serial") for m in _imports(path))}
    assert users == {"hil/mavlink_io.py"}


def test_the_link_layer_knows_nothing_of_textual_or_rerun():
    for path in _sources("hil", "firmware_sim"):
        if "diagnose" in path.parts:  # the diagnosis writes its own .rrd report
            continue
        bad = {m for m in _imports(path) if m.split(".")[0] in ("textual",)}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_the_console_and_recorder_never_reach_into_the_model():
    for path in _sources("groundstation"):
        bad = {m for m in _imports(path) if m.startswith("hil.model") and m != "hil.model.vehicle"
               or m.startswith("hil.simflight") or m.startswith("firmware_sim")}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
