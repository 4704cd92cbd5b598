"""Flying with a gamepad: evdev events -> stick demands and button actions for the console.

codes (the kernel's event codes by name), mapping (the TOML mapping, deadzone and expo),
reader (events -> state, pure), device (evdev, discovery), replay (recorded streams through a
pipe), service (the thread: find, read, lose, find again), pilot (the keyboard and the pad
combined into one MANUAL_CONTROL).
"""

from rov_hil.console.gamepad.device import EVDEV_HINT, GamepadUnavailable, evdev_available
from rov_hil.console.gamepad.mapping import Mapping, MappingError, load_mapping
from rov_hil.console.gamepad.reader import NEUTRAL_STICKS, GamepadReader, StickDemand
from rov_hil.console.gamepad.service import Gamepad, GamepadStatus

__all__ = [
           "EVDEV_HINT",
           "NEUTRAL_STICKS",
           "Gamepad",
           "GamepadReader",
           "GamepadStatus",
           "GamepadUnavailable",
           "Mapping",
           "MappingError",
           "StickDemand",
           "evdev_available",
           "load_mapping",
]
