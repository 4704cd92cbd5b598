"""The parameter file: what `hil tune` writes and `hil sim`, `hil run` and MAVProxy read.

MAVProxy's `param load` (pymavlink's mavparm.MAVParmDict.load) takes one `NAME VALUE` per
line, whitespace or a comma between them, and `#` starting a comment anywhere on a line; any
other line is "Invalid line". QGroundControl's loader (ParameterManager::readParametersFromStream)
takes only lines of five tab-separated fields (system, component, name, value, MAV_PARAM_TYPE)
and skips every other line silently. No line satisfies both: a QGC line has five fields for
MAVProxy. So the file is MAVProxy's; `write_qgc` writes the same values in QGC's format for
a second file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

from rov_hil.errors import UserError

MAX_NAME_LEN = 16  # PARAM_SET.param_id is char[16]
MAV_PARAM_TYPE_REAL32 = 9  # every parameter of this vehicle travels as a float


def format_value(value: float) -> str:
    """The shortest text that reads back as the same float32 (what the wire carries)."""
    import struct

    f32 = struct.unpack("<f", struct.pack("<f", float(value)))[0]
    for digits in range(6, 10):
        text = f"{f32:.{digits}g}"
        if struct.unpack("<f", struct.pack("<f", float(text)))[0] == f32:
            return text
    return repr(f32)


def write_params(path: str | Path, values: Mapping[str, float], header: list[str] = ()) -> None:
    """`NAME VALUE` lines (MAVProxy's `param save` layout), after `# ` header lines."""
    lines = [f"# {h}" for h in header]
    for name, value in values.items():
        _check_name(name, str(path))
        lines.append(f"{name:<16s} {format_value(value)}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_qgc(path: str | Path, values: Mapping[str, float], *, system: int = 1, component: int = 1,
              header: list[str] = ()) -> None:
    """The same values in QGroundControl's format (five tab-separated fields a line)."""
    lines = [f"# {h}" for h in header]
    lines.append("# MAV ID\tCOMPONENT ID\tPARAM NAME\tVALUE\t(TYPE)")
    for name, value in values.items():
        _check_name(name, str(path))
        lines.append(f"{system}\t{component}\t{name}\t{format_value(value)}\t{MAV_PARAM_TYPE_REAL32}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_params(path: str | Path) -> dict[str, float]:
    """NAME -> value, in file order, read as MAVProxy reads it; a one-line UserError naming
    the file and line for anything MAVProxy would not load (it skips such a line; a file
    for this vehicle should not have one)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{p}: not a parameter file (not text)") from None
    values: dict[str, float] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#")[0].strip().replace(",", " ")
        if not line:
            continue
        fields = line.split()
        where = f"{p}:{number}"
        if len(fields) != 2:
            raise UserError(f"{where}: not a parameter file line (want NAME VALUE): {raw.strip()[:60]!r}")
        name, text_value = fields
        _check_name(name, where)
        try:
            value = int(text_value[2:], 16) if text_value.lower().startswith("0x") else float(text_value)
        except ValueError:
            raise UserError(f"{where}: {name}: {text_value!r} is not a number") from None
        if not math.isfinite(value):
            raise UserError(f"{where}: {name}: {text_value} is not a finite number")
        if name in values:
            raise UserError(f"{where}: {name} is given twice")
        values[name] = float(value)
    if not values:
        raise UserError(f"{p}: no parameters in the file")
    return values


def _check_name(name: str, where: str) -> None:
    if len(name) > MAX_NAME_LEN or not name.replace("_", "").isalnum() or name.upper() != name:
        raise UserError(f"{where}: {name!r} is not a parameter name (upper case, at most {MAX_NAME_LEN} characters)")
