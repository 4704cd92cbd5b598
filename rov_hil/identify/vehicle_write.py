"""Writing fitted coefficients into a vehicle file in place, keeping its comments.

Every value of a vehicle file carries its provenance in a trailing comment (see
rov_hil/vehicles/amc_rov_iv.toml); a fitted value replaces that comment with where it came from,
e.g. `measured: BENCH.csv, 2026-12-14`. The edited text is validated as a vehicle file before
the caller writes it, so a fit can never leave behind a file the simulator refuses.
"""

from __future__ import annotations

import datetime as _dt
import tomllib
from pathlib import Path

import tomlkit
from tomlkit.items import Item

from rov_hil.errors import UserError
from rov_hil.model.vehicle import VehicleFileError, vehicle_from_dict

# Enough digits for any fit a bench or tank can support, few enough to read.
SIGNIFICANT_DIGITS = 6


def provenance(kind: str, data_path: str | Path, date: _dt.date | None = None) -> str:
    """The trailing comment of a fitted value: 'measured: BENCH.csv, YYYY-MM-DD'."""
    date = date or _dt.date.today()
    return f"{kind}: {Path(data_path).name}, {date.isoformat()}"


def _rounded(value: float) -> float:
    return float(f"{value:.{SIGNIFICANT_DIGITS}g}")


def updated_vehicle_text(
    text: str, updates: dict[tuple[str, ...], float], comment: str, source: str = "vehicle file"
) -> str:
    """The vehicle file text with each (table..., key) set to its value and trailing comment.

    Keeps every other byte (comments, alignment) as it was; raises UserError if a key is
    missing or the result is not a valid vehicle file.
    """
    doc = tomlkit.parse(text)
    for path, value in updates.items():
        *tables, key = path
        node = doc
        for name in tables:
            if name not in node:
                raise UserError(f"{source}: no [{'.'.join(tables)}] table to write {key} into")
            node = node[name]
        if key not in node:
            raise UserError(f"{source}: no key '{key}' in [{'.'.join(tables)}] to write")
        old = node[key]
        new = tomlkit.item(_rounded(value))
        new.comment(comment)
        if isinstance(old, Item):
            # Keep the comment column where it was, so the file's provenance column stays aligned.
            width = len(old.trivia.comment_ws) + len(old.as_string()) - len(new.as_string())
            new.trivia.comment_ws = " " * max(1, width)
        node[key] = new
    out = tomlkit.dumps(doc)
    try:
        vehicle_from_dict(tomllib.loads(out), source=source)
    except (VehicleFileError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"not written, the result would not be a valid vehicle file: {exc}") from None
    return out
