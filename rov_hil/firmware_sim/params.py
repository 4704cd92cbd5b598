"""The board's parameter table: names, defaults, ranges, and the checks a PARAM_SET must pass.

Each parameter has a MAVLink type (rov_hil/core/parameters.toml): REAL32, or an integer type
whose parameters refuse fractional values. A refused set leaves the old value, which the
board echoes in its PARAM_VALUE reply together with a STATUSTEXT saying why.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass

MAX_NAME_LEN = 16  # PARAM_VALUE.param_id is char[16]
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    lo: float
    hi: float
    doc: str
    integer: bool = False
    read_only: bool = False  # the board sets it (a counter); a PARAM_SET is refused
    mav_type: int = MAV_PARAM_TYPE_REAL32  # the MAV_PARAM_TYPE it travels as
    unit: str = ""

    def check(self, value: float) -> str | None:
        """Why value is refused, or None when it is acceptable."""
        # Kept within STATUSTEXT's 50 characters: the board sends this text as it is.
        if self.read_only:
            return f"{self.name} refused: read-only"
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            return f"{self.name}={value} refused: not finite"
        if not self.lo <= value <= self.hi:
            return f"{self.name}={_fmt(value)} refused: range {_fmt(self.lo)}..{_fmt(self.hi)}"
        if self.integer and value != round(value):
            return f"{self.name}={_fmt(value)} refused: not whole"
        return None


def _fmt(v: float) -> str:
    return f"{v:g}"


def float32(value: float) -> float:
    """The value as the wire carries it (float32)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


# A cross-parameter check: (table, name, value) -> refusal text or None.
Check = Callable[["ParamTable", str, float], "str | None"]


class ParamTable:
    """Ordered parameters with their values; set() validates, on_change() applies."""

    def __init__(self, specs: Iterable[ParamSpec], *, check: Check | None = None,
                 on_change: Callable[[str, float], None] | None = None) -> None:
        self.specs: dict[str, ParamSpec] = {}
        for spec in specs:
            if len(spec.name) > MAX_NAME_LEN:
                raise ValueError(f"parameter name {spec.name!r} is longer than {MAX_NAME_LEN} characters")
            if not spec.read_only and spec.check(spec.default) is not None:
                raise ValueError(f"default of {spec.name} is out of its own range")
            self.specs[spec.name] = spec
        self.names: list[str] = list(self.specs)
        self.values: dict[str, float] = {n: float32(s.default) for n, s in self.specs.items()}
        self._check = check
        self._on_change = on_change

    def __len__(self) -> int:
        return len(self.names)

    def __contains__(self, name: str) -> bool:
        return name in self.specs

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def update_reading(self, name: str, value: float) -> None:
        """The board's own update of a read-only parameter (a counter); no check, no callback."""
        if not self.specs[name].read_only:
            raise ValueError(f"{name} is not a read-only parameter")
        self.values[name] = float32(float(value))

    def set(self, name: str, value: float) -> str | None:
        """Set a parameter; return the refusal text (value unchanged) or None when accepted."""
        spec = self.specs.get(name)
        if spec is None:
            return f"unknown parameter {name}"
        reason = spec.check(value)
        if reason is None and self._check is not None:
            reason = self._check(self, name, float(value))
        if reason is not None:
            return reason
        value = float32(float(value))
        self.values[name] = value
        if self._on_change is not None:
            self._on_change(name, value)
        return None

    def override(self, assignments: Iterable[str]) -> None:
        """Apply NAME=VALUE strings (the firmware's --param option); ValueError when refused."""
        for text in assignments:
            name, sep, val = text.partition("=")
            if not sep:
                raise ValueError(f"--param wants NAME=VALUE, got {text!r}")
            try:
                value = float(val)
            except ValueError:
                raise ValueError(f"--param {name}: {val!r} is not a number") from None
            reason = self.set(name.strip().upper(), value)
            if reason is not None:
                raise ValueError(f"--param {reason}")
