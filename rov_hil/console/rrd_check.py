"""Read a .rrd back with Rerun's own CLI (`rerun rrd print -vvv`), for tests and checks.

rerun 0.41 has no dataframe API in the SDK (rerun.dataframe is gone); the bundled CLI
prints every chunk as a table. This parses those tables into rows: the index columns
(vehicle_time as seconds) and the component columns as Python values.
"""

from __future__ import annotations

import ast
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from rov_hil.recording.rerun_cli import disable_analytics, rerun_cli

_DURATION = re.compile(r"^(-)?P(?:(\d+)D)?(?:T(?:(\d+)H)?(?:(\d+)M)?(?:([\d.]+)S)?)?$")


def parse_duration_s(text: str) -> float:
    """ISO 8601 duration as rerun prints it (P0D, PT0.02S, PT1M2.5S) -> seconds."""
    m = _DURATION.match(text.strip())
    if not m:
        raise ValueError(f"not a duration: {text!r}")
    sign, d, h, mi, s = m.groups()
    total = int(d or 0) * 86400 + int(h or 0) * 3600 + int(mi or 0) * 60 + float(s or 0)
    return -total if sign else total


@dataclass
class Row:
    times: dict[str, object]  # index name -> value (vehicle_time in seconds)
    values: dict[str, object]  # component -> parsed value


def run_cli(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    cli = rerun_cli()
    if cli is None:
        raise FileNotFoundError("the rerun CLI is not installed beside this Python")
    disable_analytics()
    return subprocess.run([cli, *args], capture_output=True, text=True, timeout=timeout_s)


def verify(rrd: str | Path) -> tuple[bool, str]:
    out = run_cli("rrd", "verify", str(rrd))
    return out.returncode == 0, (out.stdout + out.stderr).strip()


def entity_rows(rrd: str | Path, entity: str) -> list[Row]:
    """Every row of one entity (static rows included, with no times), in print order."""
    out = run_cli("rrd", "print", "-vvv", "--entity", entity, str(rrd))
    if out.returncode != 0:
        raise RuntimeError(f"rerun rrd print failed: {out.stderr.strip()[-500:]}")
    rows: list[Row] = []
    header: list[str] | None = None
    for line in out.stdout.splitlines():
        s = line.strip()
        if not s.startswith("│ │"):
            if s.startswith("Chunk("):
                header = None
            continue
        cells = [c.strip() for c in s.strip("│").strip().strip("│").split("┆")]
        if header is None and cells and cells[0] == "RowId":
            header = cells
            continue
        if header is None or not cells or not cells[0].startswith("row_"):
            continue
        times: dict[str, object] = {}
        values: dict[str, object] = {}
        for name, cell in zip(header[1:], cells[1:]):
            if name == "log_time" or name == "log_tick":
                times[name] = cell
            elif ":" not in name:  # an index of ours
                times[name] = parse_duration_s(cell) if cell.startswith(("P", "-P")) else cell
            else:
                values[name] = _value(cell)
        rows.append(Row(times, values))
    return rows


def _value(cell: str):
    if cell in ("null", ""):
        return None
    try:
        return ast.literal_eval(cell)
    except (ValueError, SyntaxError):
        return cell


def stats(rrd: str | Path) -> str:
    out = run_cli("rrd", "stats", str(rrd))
    return out.stdout
