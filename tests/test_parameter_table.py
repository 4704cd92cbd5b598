"""The vehicle's one parameter table (rov_hil/core/parameters.toml): both firmwares and the
docs take their parameters from it, and a wrong table is refused in one line."""

from __future__ import annotations

import dataclasses
import re
import subprocess
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rov_hil.control.autopilot import PARAMETERS, AutopilotParams
from rov_hil.core.parameters import TABLE, parse_table
from rov_hil.firmware_sim.board_params import param_specs, resolve_default
from rov_hil.firmware_sim.params_codegen import cpp_header, docs_with_list
from rov_hil.model import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "ROV-LINK.md"

ENTRY = """
[table]
eeprom_version = 1

[[param]]
name = "GOOD_ONE"
type = "REAL32"
default = 1.0
min = 0.0
max = 2.0
unit = "s"
on = ["board", "sim"]
doc = "a parameter"
"""


def test_the_docs_parameter_list_is_the_tables():
    text = DOCS.read_text()
    assert docs_with_list(text) == text, (
        "docs/ROV-LINK.md's parameter list is stale: "
        "python -m rov_hil.firmware_sim.params_codegen docs docs/ROV-LINK.md"
    )


def test_the_board_builds_its_table_from_the_parameter_table():
    """`make -C firmware params` leaves the generated header equal to what the table gives now."""
    if subprocess.run(["which", "make"], capture_output=True).returncode != 0:
        pytest.skip("no make")
    made = subprocess.run(["make", "--no-print-directory", "-C", str(ROOT / "firmware"), "params"],
                          capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stdout + made.stderr
    header = (ROOT / "firmware" / "build" / "gen" / "params_table.h").read_text()
    assert header == cpp_header()
    names = re.findall(r'\{"([A-Z0-9_]+)",', header)
    assert names == [r.name for r in TABLE.on("board")]


@pytest.mark.parametrize("hil_sensors", [False, True])
def test_the_emulated_firmware_offers_the_tables_rows_in_its_order(hil_sensors):
    specs = param_specs(load_vehicle(), 1.0, hil_sensors)
    rows = TABLE.on("hil" if hil_sensors else "sim")
    assert [s.name for s in specs] == [r.name for r in rows]
    for spec, row in zip(specs, rows):
        assert (spec.integer, spec.read_only, spec.mav_type, spec.unit) == (
            row.integer, row.read_only, row.mav_param_type, row.unit)
        assert spec.lo <= row.lo and spec.hi >= row.hi  # a range only ever widens to hold its default


def test_the_autopilot_takes_its_parameters_names_and_bounds_from_the_table():
    fields = {f.name for f in dataclasses.fields(AutopilotParams)}
    assert set(PARAMETERS) == fields
    budget_sized = AutopilotParams.for_budget(load_vehicle().relay_budget)
    for field, (name, lo, hi) in PARAMETERS.items():
        row = TABLE.row(name)
        assert (row.field, row.lo, row.hi) == (field, lo, hi)
        assert lo <= getattr(budget_sized, field) <= hi
        assert resolve_default(row, load_vehicle()) == getattr(budget_sized, field)


def test_the_boards_relay_constants_follow_the_vehicle_files_budget():
    """Halving the target life doubles each relay's allowed rate in the generated header."""
    vehicle = load_vehicle()
    budget = vehicle.relay_budget
    half_life = dataclasses.replace(budget, target_life_h=budget.target_life_h / 2)
    shorter = dataclasses.replace(vehicle, relay_budget=half_life)

    def rate(v) -> float:
        return float(re.search(r"RELAY_BUDGET_EN_PER_S = ([0-9.e+-]+)f;", cpp_header(vehicle=v)).group(1))

    assert rate(vehicle) == pytest.approx(budget.allowed_per_min("P_EN") / 60.0, rel=1e-6)
    assert rate(shorter) == pytest.approx(2 * rate(vehicle), rel=1e-6)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (("type = \"REAL32\"", "type = \"DOUBLE\""), "type 'DOUBLE'"),
        (("default = 1.0", "default = 3.0"), "outside 0..2"),
        (("default = 1.0", "default = \"nowhere\""), "neither a number nor a derived default"),
        (("unit = \"s\"", "unit = \"s\"\ncolour = 1"), "unknown key(s) colour"),
        (("on = [\"board\", \"sim\"]", "on = [\"moon\"]"), "each of board, sim, hil"),
        (("type = \"REAL32\"\ndefault = 1.0\nmin = 0.0", "type = \"INT8\"\ndefault = 1.0\nmin = 0.5"),
         "INT8 takes whole numbers"),
        (("name = \"GOOD_ONE\"", "name = \"A_NAME_FAR_TOO_LONG\""), "1..16 upper-case"),
        (("eeprom_version = 1", "eeprom_version = 0"), "eeprom_version"),
        (("min = 0.0\nmax = 2.0", "min = 2.0\nmax = 0.0"), "are not a range"),
    ],
)
def test_a_wrong_table_is_refused_in_one_line_that_names_it(change, words):
    old, new = change
    assert old in ENTRY
    with pytest.raises(ValueError) as err:
        parse_table(ENTRY.replace(old, new, 1), "test.toml")
    message = str(err.value)
    assert words in message and "\n" not in message and message.startswith("test.toml")


def test_a_name_given_twice_and_a_stored_board_parameter_after_a_read_only_one_are_refused():
    twice = ENTRY + ENTRY.split("[table]\neeprom_version = 1\n")[1]
    with pytest.raises(ValueError, match="GOOD_ONE named twice"):
        parse_table(twice)
    late = ENTRY.replace('doc = "a parameter"', 'doc = "a parameter"\nread_only = true') + (
        ENTRY.split("eeprom_version = 1\n")[1].replace("GOOD_ONE", "LATE_ONE"))
    with pytest.raises(ValueError, match="read-only parameters must come after"):
        parse_table(late)


@given(lo=st.floats(-1e6, 1e6), span=st.floats(0, 1e6), share=st.floats(0, 1),
       kind=st.sampled_from(["REAL32", "INT8", "INT16", "INT32"]))
def test_any_consistent_row_parses_and_its_default_passes_its_own_check(lo, span, share, kind):
    from rov_hil.firmware_sim.params import ParamSpec

    if kind != "REAL32":
        lo, span = float(round(max(-100.0, min(100.0, lo)))), float(round(min(span, 20.0)))
    default = lo + share * span
    if kind != "REAL32":
        default = float(round(default))
    text = (ENTRY.replace("type = \"REAL32\"", f"type = \"{kind}\"").replace("default = 1.0", f"default = {default!r}")
            .replace("min = 0.0", f"min = {lo!r}").replace("max = 2.0", f"max = {lo + span!r}"))
    row = parse_table(text).rows[0]
    spec = ParamSpec(row.name, row.default, row.lo, row.hi, row.doc, integer=row.integer, mav_type=row.mav_param_type)
    assert spec.check(row.default) is None
