"""The gamepad mapping: which axis drives which demand, its deadzone and expo, and what each
button does. Read from a small TOML file (the packaged default.toml, or the pilot's own copy),
checked on load: every mistake is one line naming the file and the key.

Shaping (pure): a raw reading normalised to -1..1 is zero inside the deadzone, rescaled so the
demand starts from zero at its edge (no jump), then curved by expo: y = (1 - e) x + e x^3,
finer near the centre and still full at full deflection.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from rov_hil.console.gamepad.codes import ABS_CODES, EV_ABS, EV_KEY, KEY_CODES
from rov_hil.core.numbers import finite_float, shown
from rov_hil.errors import UserError
from rov_hil.telemetry import MODES

AXIS_NAMES = ("forward", "lateral", "vertical", "yaw")
SIMPLE_ACTIONS = ("arm", "disarm", "arm_toggle", "all_stop", "gain_up", "gain_down")
MODE_ACTIONS = tuple(f"mode {m}" for m in ("MANUAL", "STABILIZE", "ALT_HOLD", "POSHOLD", "SURFACE", "GUIDED", "AUTO"))
ACTIONS = SIMPLE_ACTIONS + MODE_ACTIONS
assert all(a.split()[1] in MODES for a in MODE_ACTIONS)
HAT_AXES = ("ABS_HAT0X", "ABS_HAT0Y")
DEADZONE_MAX = 0.5

DEFAULT_MAPPING_FILE = "default.toml"

# What an Xbox-style pad's buttons are called on the pad itself (xpad's names), for the pilot.
PAD_LABELS = {
    "BTN_START": "Start", "BTN_SELECT": "Back", "BTN_MODE": "Guide", "BTN_A": "A", "BTN_SOUTH": "A",
    "BTN_B": "B", "BTN_EAST": "B", "BTN_X": "X", "BTN_NORTH": "X", "BTN_Y": "Y", "BTN_WEST": "Y",
    "BTN_TL": "LB", "BTN_TR": "RB", "BTN_THUMBL": "left stick press", "BTN_THUMBR": "right stick press",
    "ABS_HAT0Y-": "D-pad up", "ABS_HAT0Y+": "D-pad down", "ABS_HAT0X-": "D-pad left", "ABS_HAT0X+": "D-pad right",
    "BTN_DPAD_UP": "D-pad up", "BTN_DPAD_DOWN": "D-pad down", "BTN_DPAD_LEFT": "D-pad left",
    "BTN_DPAD_RIGHT": "D-pad right",
}


def pad_label(control: str) -> str:
    """'Start (BTN_START)': the pad's name for a control and the mapping file's."""
    label = PAD_LABELS.get(control)
    return f"{label} ({control})" if label else control


class MappingError(UserError, ValueError):
    """A mapping file that cannot be used; str() is one line naming the file and the key."""


@dataclass(frozen=True)
class AxisMap:
    demand: str  # one of AXIS_NAMES
    source: str  # ABS_* name
    code: int
    invert: bool = False
    deadzone: float = 0.1
    expo: float = 0.0

    def shape(self, x: float) -> float:
        """Normalised reading in -1..1 -> demand in -1..1."""
        return shape(-x if self.invert else x, self.deadzone, self.expo)


@dataclass(frozen=True)
class ButtonMap:
    control: str  # as written in the file: BTN_START, "ABS_HAT0Y-"
    ev_type: int  # EV_KEY, or EV_ABS for a hat direction
    code: int
    direction: int  # hat: -1 or +1; a key: +1
    action: str  # one of ACTIONS


@dataclass(frozen=True)
class Mapping:
    axes: dict[str, AxisMap]  # demand name -> its axis
    buttons: tuple[ButtonMap, ...] = ()
    source: str = "(packaged default)"

    @property
    def axis_codes(self) -> tuple[int, ...]:
        return tuple(a.code for a in self.axes.values())

    def button_for(self, ev_type: int, code: int, direction: int = 1) -> ButtonMap | None:
        for b in self.buttons:
            if b.ev_type == ev_type and b.code == code and b.direction == direction:
                return b
        return None

    def controls_for(self, action: str) -> list[str]:
        return [b.control for b in self.buttons if b.action == action]


def shape(x: float, deadzone: float, expo: float) -> float:
    """Deadzone, then expo, on a value in -1..1 (clipped first)."""
    if not math.isfinite(x):
        return 0.0
    a = min(1.0, abs(x))
    if a <= deadzone:
        return 0.0
    y = (a - deadzone) / (1.0 - deadzone)
    y = (1.0 - expo) * y + expo * y ** 3
    return math.copysign(min(1.0, y), x)


def default_mapping_text() -> str:
    return resources.files("rov_hil.console.gamepad").joinpath(DEFAULT_MAPPING_FILE).read_text(encoding="utf-8")


def load_mapping(path: str | Path | None = None) -> Mapping:
    """The mapping in `path` (None: the packaged default). Raises MappingError (one line)."""
    if path is None:
        return parse_mapping(default_mapping_text(), "packaged gamepad mapping")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MappingError(f"gamepad mapping {p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MappingError(f"gamepad mapping {p}: cannot read it: {exc}") from None
    return parse_mapping(text, f"gamepad mapping {p}")


def parse_mapping(text: str, where: str = "gamepad mapping") -> Mapping:
    try:
        doc = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to read
        raise MappingError(f"{where}: not valid TOML: {exc}") from None

    def fail(key: str, why: str):
        raise MappingError(f"{where}: {key}: {why}")

    for key in doc:
        if key not in ("axes", "buttons"):
            fail(key, "unknown table (expected [axes.NAME] and [buttons])")
    axes_doc = doc.get("axes", {})
    if not isinstance(axes_doc, dict) or not axes_doc:
        fail("axes", "no axes mapped (expected [axes.forward], [axes.vertical], [axes.yaw], [axes.lateral])")
    axes: dict[str, AxisMap] = {}
    used: dict[str, str] = {}
    for name, spec in axes_doc.items():
        key = f"axes.{name}"
        if name not in AXIS_NAMES:
            fail(key, f"unknown demand (choose from {', '.join(AXIS_NAMES)})")
        if not isinstance(spec, dict):
            fail(key, "must be a table with source = \"ABS_...\"")
        for k in spec:
            if k not in ("source", "invert", "deadzone", "expo"):
                fail(f"{key}.{k}", "unknown key (expected source, invert, deadzone, expo)")
        source = spec.get("source")
        if not isinstance(source, str):
            fail(f"{key}.source", "missing or not a string (an evdev axis such as \"ABS_Y\")")
        if source not in ABS_CODES or source in HAT_AXES:
            fail(f"{key}.source", f"'{source}' is not a stick axis (choose from "
                                  f"{', '.join(n for n in ABS_CODES if n not in HAT_AXES)})")
        if source in used:
            fail(f"{key}.source", f"'{source}' already drives axes.{used[source]}")
        used[source] = name
        invert = spec.get("invert", False)
        if not isinstance(invert, bool):
            fail(f"{key}.invert", "must be true or false")
        deadzone = _number(spec.get("deadzone", 0.1), f"{key}.deadzone", fail)
        if not 0.0 <= deadzone < DEADZONE_MAX:
            fail(f"{key}.deadzone", f"{deadzone:g} out of range (0 <= deadzone < {DEADZONE_MAX:g})")
        expo = _number(spec.get("expo", 0.0), f"{key}.expo", fail)
        if not 0.0 <= expo <= 1.0:
            fail(f"{key}.expo", f"{expo:g} out of range (0 .. 1)")
        axes[name] = AxisMap(name, source, ABS_CODES[source], invert, deadzone, expo)

    buttons_doc = doc.get("buttons", {})
    if not isinstance(buttons_doc, dict):
        fail("buttons", "must be a table of BUTTON = \"action\"")
    buttons: list[ButtonMap] = []
    for control, action in buttons_doc.items():
        key = f"buttons.{control}"
        if not isinstance(action, str) or action not in ACTIONS:
            fail(key, f"unknown action {action!r} (choose from {', '.join(ACTIONS)})")
        if control in KEY_CODES:
            buttons.append(ButtonMap(control, EV_KEY, KEY_CODES[control], 1, action))
        elif control[:-1] in HAT_AXES and control[-1] in "+-":
            if control[:-1] in used:
                fail(key, f"{control[:-1]} already drives axes.{used[control[:-1]]}")
            buttons.append(ButtonMap(control, EV_ABS, ABS_CODES[control[:-1]], -1 if control[-1] == "-" else 1, action))
        else:
            fail(key, "not a button: an evdev BTN_* name, or a D-pad direction such as \"ABS_HAT0Y-\"")
    seen: dict[tuple[int, int, int], str] = {}
    for b in buttons:  # BTN_A and BTN_SOUTH are one button
        k = (b.ev_type, b.code, b.direction)
        if k in seen:
            fail(f"buttons.{b.control}", f"the same button as buttons.{seen[k]}")
        seen[k] = b.control
    return Mapping(axes=axes, buttons=tuple(buttons), source=where)


def _number(value, key: str, fail) -> float:
    number = finite_float(value)
    if number is None:
        fail(key, f"must be a number, got {shown(value)}")
    return number
