"""Reading the bench and tank CSV files: every cell a finite number in its column's range, or
a one-line error naming the file, the line and the column."""

from __future__ import annotations

import csv
import difflib
import math
from dataclasses import dataclass
from pathlib import Path

from rov_hil.errors import UserError


@dataclass(frozen=True)
class Table:
    """Columns of a CSV file by name; `lines` holds the file line number of every row."""

    path: Path
    columns: dict[str, list]
    lines: list[int]

    def __len__(self) -> int:
        return len(self.lines)


def read_table(
    path: str | Path,
    numeric: dict[str, tuple[float, float]],
    text: tuple[str, ...] = (),
    optional_text: tuple[str, ...] = (),
) -> Table:
    """Read a CSV with a header row: `numeric` columns (name -> the range a value must lie in)
    as finite floats, others as strings.

    Blank lines and lines starting with '#' are skipped, so a bench log can carry notes.
    Every error is one line naming the file (and line, for a bad cell).
    """
    path = Path(path)
    try:
        raw = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    numbered = [
        (i, line)
        for i, line in enumerate(raw.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not numbered:
        raise UserError(f"{path}: empty file, expected a header row with {', '.join((*numeric, *text))}")
    rows = list(csv.reader([line for _, line in numbered]))
    header = [h.strip() for h in rows[0]]
    for name in (*numeric, *text):
        if name not in header:
            close = difflib.get_close_matches(name, header, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise UserError(f"{path}: missing column '{name}' (columns are: {', '.join(header)}{hint})")
    wanted = [c for c in (*numeric, *text, *optional_text) if c in header]
    index = {name: header.index(name) for name in wanted}
    columns: dict[str, list] = {name: [] for name in wanted}
    lines: list[int] = []
    for (lineno, _), row in zip(numbered[1:], rows[1:]):
        if len(row) < len(header):
            raise UserError(f"{path} line {lineno}: {len(row)} cells, the header has {len(header)}")
        for name in wanted:
            cell = row[index[name]].strip()
            if name in numeric:
                try:
                    value = float(cell)
                except ValueError:
                    raise UserError(f"{path} line {lineno}: column '{name}' is not a number: {cell!r}") from None
                if not math.isfinite(value):
                    raise UserError(f"{path} line {lineno}: column '{name}' is not a finite number: {cell!r}")
                lo, hi = numeric[name]
                if not lo <= value <= hi:
                    raise UserError(f"{path} line {lineno}: column '{name}' must be within [{lo:g}, {hi:g}], "
                                    f"got {value:g}")
                columns[name].append(value)
            else:
                columns[name].append(cell)
        lines.append(lineno)
    return Table(path, columns, lines)
