"""Parameters onto a vehicle over its link: PARAM_SET each, read every one back, say why not.

Before anything is sent, the vehicle's own list (PARAM_REQUEST_LIST) says which names it
has, and the parameter table (rov_hil.tune.space.table) which values are inside its
bounds: a name the vehicle lacks, or a value it would refuse, is refused here and not sent.
The rest are set one by one; the vehicle answers each with PARAM_VALUE (the new value, or
the old one when it refused, after a STATUSTEXT saying why), and each is read back with
PARAM_REQUEST_READ, so what the report says is what the vehicle holds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from rov_hil.firmware_sim.params import ParamSpec, float32
from rov_hil.link.requests import LinkTimeout
from rov_hil.telemetry import Frame, ParamSet, ParamValue, StatusText
from rov_hil.tune.paramfile import format_value


@dataclass(frozen=True)
class UploadLine:
    name: str
    wanted: float
    status: str  # "set", "unchanged" (already held), "refused" (by the vehicle), "not sent"
    held: float | None = None  # what the vehicle holds afterwards (read back), None if it has no such parameter
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.status in ("set", "unchanged")

    @property
    def absent(self) -> bool:
        return self.status == "not sent" and self.held is None

    def line(self) -> str:
        want = format_value(self.wanted)
        if self.status == "set":
            return f"{self.name} = {want}: set, read back {format_value(self.held)}"
        if self.status == "unchanged":
            return f"{self.name} = {want}: already held"
        held = f"; it holds {format_value(self.held)}" if self.held is not None else ""
        return f"{self.name} = {want}: {self.status} ({self.reason}){held}"


def precheck(values: Mapping[str, float], on_vehicle: Mapping[str, float],
             table: Mapping[str, ParamSpec]) -> dict[str, str]:
    """name -> why it is not sent: the vehicle has no such parameter, or the table refuses the value."""
    refused = {}
    for name, value in values.items():
        if name not in on_vehicle:
            refused[name] = "the vehicle has no such parameter"
            continue
        spec = table.get(name)
        reason = spec.check(value) if spec is not None else None
        if reason is not None:
            refused[name] = reason
    return refused


def upload(link, values: Mapping[str, float], table: Mapping[str, ParamSpec], *,
           timeout_s: float = 2.0, retries: int = 2) -> list[UploadLine]:
    """Set `values` on the vehicle behind `link` (a connected VehicleLink); one line per name."""
    listing: dict[str, ParamValue] = link.param_list()
    held = {n: float(p.value) for n, p in listing.items()}
    refused = precheck(values, held, table)
    lines: dict[str, UploadLine] = {}
    for name, reason in refused.items():
        lines[name] = UploadLine(name, values[name], "not sent", held.get(name), reason)
    for name, value in values.items():
        if name in refused:
            continue
        if held[name] == float32(value):
            lines[name] = UploadLine(name, value, "unchanged", held[name])
            continue
        reply, texts = _set(link, name, value, timeout_s, retries)
        if reply is None:
            lines[name] = UploadLine(name, value, "refused", None, f"no PARAM_VALUE within {timeout_s:g} s")
        elif float32(reply.value) == float32(value):
            lines[name] = UploadLine(name, value, "set", float(reply.value))
        else:
            why = texts[-1] if texts else "the vehicle kept its value"
            lines[name] = UploadLine(name, value, "refused", float(reply.value), why)
    for name, line in list(lines.items()):
        if line.status != "set":
            continue
        try:
            back = float(link.param_get(name, timeout_s=timeout_s).value)
        except LinkTimeout:
            lines[name] = UploadLine(name, line.wanted, "refused", None, "set, but it could not be read back")
            continue
        if back != float32(line.wanted):
            lines[name] = UploadLine(name, line.wanted, "refused", back, "read back another value")
        else:
            lines[name] = UploadLine(name, line.wanted, "set", back)
    return [lines[n] for n in values]


def _set(link, name: str, value: float, timeout_s: float, retries: int) -> tuple[ParamValue | None, list[str]]:
    """PARAM_SET and its PARAM_VALUE reply, with the STATUSTEXTs about it that came first."""
    texts: list[str] = []

    def reply(f: Frame) -> bool:
        r = f.record
        if isinstance(r, StatusText) and r.text.startswith(name):
            texts.append(r.text)
        return isinstance(r, ParamValue) and r.param_id == name

    for _ in range(retries + 1):
        frame = link.wait_for(reply, timeout_s, before=lambda: link.send(
            ParamSet(name, float(value), target_system=link.target_system, target_component=link.target_component)))
        if frame is not None:
            return frame.record, texts
    return None, texts


def summary(lines: list[UploadLine]) -> str:
    bad = [x for x in lines if not x.ok]
    if not bad:
        return f"all {len(lines)} parameters held by the vehicle"
    return f"{len(lines) - len(bad)} of {len(lines)} parameters held; not held: {', '.join(x.name for x in bad)}"
