"""`--gamepad auto|PATH|none` and `--gamepad-map FILE` as `hil run` and the console take them.

Default: auto when python-evdev is installed, none otherwise, with one line saying how to get
it. A mapping file that does not load, a PATH that is not a gamepad or cannot be opened, and
an explicit --gamepad without python-evdev are errors (one line); a pad not plugged in yet
is not: the console says so and picks it up when it appears.
"""

from __future__ import annotations

from dataclasses import dataclass

from rov_hil.console.gamepad.device import EVDEV_HINT, GamepadUnavailable, evdev_available, open_gamepad
from rov_hil.console.gamepad.mapping import Mapping, load_mapping
from rov_hil.console.gamepad.service import Gamepad


@dataclass(frozen=True)
class GamepadChoice:
    spec: str  # auto | PATH | none
    mapping: Mapping | None
    note: str  # one line for the terminal and the console's message log


def choose_gamepad(spec: str | None, map_path=None) -> GamepadChoice:
    """Check the options; raises MappingError or GamepadUnavailable (one line) for what the
    user must fix."""
    mapping = load_mapping(map_path)
    if spec is None:
        if not evdev_available():
            return GamepadChoice("none", mapping, f"no gamepad: {EVDEV_HINT} to fly with one")
        spec = "auto"
    if spec == "none":
        return GamepadChoice("none", mapping, "gamepad off (--gamepad none): keyboard only")
    if not evdev_available():
        raise GamepadUnavailable(f"--gamepad {spec}: {EVDEV_HINT}")
    try:
        src = open_gamepad(spec, mapping)
    except GamepadUnavailable as exc:
        text = str(exc)
        if spec == "auto" or "no such device" in text:  # not plugged in yet: wait for it
            return GamepadChoice(spec, mapping, f"gamepad: {text}; the keyboard flies until one is plugged in")
        raise
    note = f"gamepad: {src.name} ({src.path})"
    src.close()
    return GamepadChoice(spec, mapping, note)


def gamepad_service(choice: GamepadChoice) -> Gamepad | None:
    """The service for the choice (not started), or None for "none"."""
    if choice.spec == "none" or choice.mapping is None:
        return None
    return Gamepad(choice.spec, choice.mapping)
