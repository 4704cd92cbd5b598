"""The vehicle's parameter table: every parameter both firmwares offer over MAVLink.

The table is data, `parameters.toml` beside this module: names, defaults, bounds, units,
MAVLink types, read-only flags and a line of meaning each. The emulated firmware builds its
table from it at run time (rov_hil.firmware_sim.board_params), the board's C++ table and
docs/ROV-LINK.md's list are generated from it (rov_hil.firmware_sim.params_codegen), and the
onboard autopilot reads its parameters' names and bounds here (rov_hil.control.autopilot).

A default is a number, or names where the number comes from for the vehicle in hand
(DERIVED_DEFAULTS); resolving it needs the model, which this module does not know.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources

# MAV_PARAM_TYPE values of the types the table uses.
MAV_PARAM_TYPES = {"INT8": 2, "INT16": 4, "INT32": 6, "REAL32": 9}
# The firmwares a parameter can be on: the board, the emulated firmware with its simulated
# plant, the emulated firmware fed HIL_SENSOR.
FLAVOURS = ("board", "sim", "hil")
# Where a default that is not a number comes from ("vehicle.", "noise.", "gyro_bias." take a field).
DERIVED_DEFAULTS = ("autopilot", "relay_cycle", "speed", "field_declination")
DERIVED_PREFIXES = ("vehicle.", "noise.", "gyro_bias.")
NAME_LEN = 16  # PARAM_VALUE.param_id is char[16]
_INT_RANGE = {"INT8": (-128, 127), "INT16": (-32768, 32767), "INT32": (-2**31, 2**31 - 1)}


@dataclass(frozen=True)
class ParamRow:
    """One parameter of the table, before its default is resolved for a vehicle."""

    name: str
    type: str  # a key of MAV_PARAM_TYPES
    default: float | str  # a number, or a derived default (DERIVED_DEFAULTS, DERIVED_PREFIXES)
    lo: float
    hi: float
    unit: str
    on: tuple[str, ...]
    doc: str
    read_only: bool = False
    widen: bool = False  # a derived default outside [lo, hi] widens the range to hold it
    field: str | None = None  # the AutopilotParams field of an "autopilot" default

    @property
    def integer(self) -> bool:
        """Whole numbers only (an integer MAVLink type)."""
        return self.type != "REAL32"

    @property
    def mav_param_type(self) -> int:
        return MAV_PARAM_TYPES[self.type]

    @property
    def derived(self) -> bool:
        return isinstance(self.default, str)


@dataclass(frozen=True)
class Table:
    rows: tuple[ParamRow, ...]
    eeprom_version: int  # the board's stored layout: changes with its writable parameters

    def on(self, flavour: str) -> tuple[ParamRow, ...]:
        """The parameters of one firmware, in table order."""
        if flavour not in FLAVOURS:
            raise ValueError(f"no firmware {flavour!r}; the firmwares are {', '.join(FLAVOURS)}")
        return tuple(r for r in self.rows if flavour in r.on)

    def row(self, name: str) -> ParamRow:
        for r in self.rows:
            if r.name == name:
                return r
        raise KeyError(name)


def _row(entry: dict, where: str) -> ParamRow:
    known = {"name", "type", "default", "min", "max", "unit", "on", "doc", "read_only", "widen", "field"}
    unknown = set(entry) - known
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    missing = {"name", "type", "default", "min", "max", "unit", "on", "doc"} - set(entry)
    if missing:
        raise ValueError(f"{where}: missing {', '.join(sorted(missing))}")
    name = entry["name"]
    where = f"{where} ({name})"
    if not isinstance(name, str) or not name or len(name) > NAME_LEN or name != name.upper():
        raise ValueError(f"{where}: a name is 1..{NAME_LEN} upper-case characters")
    if entry["type"] not in MAV_PARAM_TYPES:
        raise ValueError(f"{where}: type {entry['type']!r} is not one of {', '.join(MAV_PARAM_TYPES)}")
    on = tuple(entry["on"])
    if not on or not set(on) <= set(FLAVOURS):
        raise ValueError(f"{where}: on = {list(on)}: each of {', '.join(FLAVOURS)}")
    default = entry["default"]
    if isinstance(default, str):
        if default not in DERIVED_DEFAULTS and not default.startswith(DERIVED_PREFIXES):
            raise ValueError(f"{where}: default {default!r} is neither a number nor a derived default")
        if (default == "autopilot") != ("field" in entry):
            raise ValueError(f"{where}: an \"autopilot\" default needs its field, and only it has one")
    elif isinstance(default, bool) or not isinstance(default, (int, float)):
        raise ValueError(f"{where}: default {default!r} is not a number")
    lo, hi = float(entry["min"]), float(entry["max"])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"{where}: min {lo:g} and max {hi:g} are not a range")
    row = ParamRow(name, entry["type"], float(default) if not isinstance(default, str) else default, lo, hi,
                   str(entry["unit"]), on, str(entry["doc"]), bool(entry.get("read_only", False)),
                   bool(entry.get("widen", False)), entry.get("field"))
    if row.integer:
        t_lo, t_hi = _INT_RANGE[row.type]
        if lo != round(lo) or hi != round(hi) or lo < t_lo or hi > t_hi:
            raise ValueError(f"{where}: {row.type} takes whole numbers in {t_lo}..{t_hi}, not {lo:g}..{hi:g}")
    if not row.derived and not row.read_only and not lo <= row.default <= hi:
        raise ValueError(f"{where}: default {row.default:g} is outside {lo:g}..{hi:g}")
    return row


def parse_table(text: str, source: str = "parameters.toml") -> Table:
    """The table from TOML text; ValueError (one line, naming the entry) when it is wrong."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: {exc}") from None
    entries = data.get("param")
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{source}: no [[param]] entries")
    rows = tuple(_row(e, f"{source}: param {i + 1}") for i, e in enumerate(entries))
    names = [r.name for r in rows]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ValueError(f"{source}: {', '.join(sorted(dup))} named twice")
    board = [r for r in rows if "board" in r.on]
    first_ro = next((i for i, r in enumerate(board) if r.read_only), len(board))
    if any(not r.read_only for r in board[first_ro:]):
        raise ValueError(f"{source}: the board's read-only parameters must come after its stored ones")
    version = data.get("table", {}).get("eeprom_version")
    if not isinstance(version, int) or not 0 < version < 256:
        raise ValueError(f"{source}: [table] eeprom_version must be a whole number 1..255")
    return Table(rows, version)


def load_table() -> Table:
    """The packaged table."""
    text = resources.files("rov_hil.core").joinpath("parameters.toml").read_text(encoding="utf-8")
    return parse_table(text, "rov_hil/core/parameters.toml")


TABLE = load_table()


def autopilot_parameters() -> dict[str, tuple[str, float, float]]:
    """AutopilotParams field -> (MAVLink parameter id, lowest, highest accepted value)."""
    return {r.field: (r.name, r.lo, r.hi) for r in TABLE.rows if r.field is not None}
