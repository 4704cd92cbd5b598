"""The few Linux input event codes the gamepad room speaks, by name.

The values are the kernel's (linux/input-event-codes.h, a stable ABI); they are kept here so
the mapping file, the reader and the recorded streams work without python-evdev installed
(only opening a real device needs it). tests/test_gamepad_codes.py checks every entry
against the header and against evdev.ecodes.
"""

from __future__ import annotations

EV_SYN = 0x00
EV_KEY = 0x01
EV_ABS = 0x03

SYN_REPORT = 0
SYN_DROPPED = 3  # the kernel's buffer overflowed: state must be re-read from the device

INPUT_PROP_ACCELEROMETER = 0x06  # a pad's motion sensors: six axes, but no sticks

ABS_CODES: dict[str, int] = {
    "ABS_X": 0x00, "ABS_Y": 0x01, "ABS_Z": 0x02,
    "ABS_RX": 0x03, "ABS_RY": 0x04, "ABS_RZ": 0x05,
    "ABS_THROTTLE": 0x06, "ABS_RUDDER": 0x07, "ABS_GAS": 0x09, "ABS_BRAKE": 0x0A,
    "ABS_HAT0X": 0x10, "ABS_HAT0Y": 0x11,
}

# Button names; the letter names are aliases the kernel defines (BTN_X is BTN_NORTH, BTN_Y is
# BTN_WEST): the xpad driver reports an Xbox pad's X and Y buttons as BTN_X and BTN_Y.
KEY_CODES: dict[str, int] = {
    "BTN_SOUTH": 0x130, "BTN_A": 0x130,
    "BTN_EAST": 0x131, "BTN_B": 0x131,
    "BTN_C": 0x132,
    "BTN_NORTH": 0x133, "BTN_X": 0x133,
    "BTN_WEST": 0x134, "BTN_Y": 0x134,
    "BTN_Z": 0x135,
    "BTN_TL": 0x136, "BTN_TR": 0x137, "BTN_TL2": 0x138, "BTN_TR2": 0x139,
    "BTN_SELECT": 0x13A, "BTN_START": 0x13B, "BTN_MODE": 0x13C,
    "BTN_THUMBL": 0x13D, "BTN_THUMBR": 0x13E,
    "BTN_DPAD_UP": 0x220, "BTN_DPAD_DOWN": 0x221, "BTN_DPAD_LEFT": 0x222, "BTN_DPAD_RIGHT": 0x223,
    # joysticks (flight sticks, some generic pads) number their buttons from BTN_TRIGGER
    "BTN_TRIGGER": 0x120, "BTN_THUMB": 0x121, "BTN_THUMB2": 0x122, "BTN_TOP": 0x123,
    "BTN_TOP2": 0x124, "BTN_PINKIE": 0x125, "BTN_BASE": 0x126, "BTN_BASE2": 0x127,
    "BTN_BASE3": 0x128, "BTN_BASE4": 0x129, "BTN_BASE5": 0x12A, "BTN_BASE6": 0x12B,
}

# The ranges a gamepad's or a joystick's buttons live in (BTN_JOYSTICK .. BTN_THUMBR):
# a device with a key there is a game controller, not a keyboard or a touchpad.
GAME_BUTTONS = range(0x120, 0x13F)

ABS_NAMES: dict[int, str] = {}
for _name, _code in ABS_CODES.items():
    ABS_NAMES.setdefault(_code, _name)
KEY_NAMES: dict[int, str] = {}
for _name, _code in KEY_CODES.items():
    KEY_NAMES.setdefault(_code, _name)  # the first name listed: the positional one (BTN_SOUTH)
del _name, _code


def abs_name(code: int) -> str:
    return ABS_NAMES.get(code, f"ABS_{code:#04x}")


def key_name(code: int) -> str:
    return KEY_NAMES.get(code, f"KEY_{code:#05x}")
