"""The gamepad room's event codes are the kernel's: checked against the header and evdev."""

import re
from pathlib import Path

import pytest

from rov_hil.console.gamepad import codes

HEADER = Path("/usr/include/linux/input-event-codes.h")


def header_defines() -> dict[str, int]:
    text = HEADER.read_text()
    raw = dict(re.findall(r"^#define\s+(\w+)\s+(\w+)", text, flags=re.M))
    out: dict[str, int] = {}
    for name, value in raw.items():
        while value in raw:  # aliases such as BTN_A -> BTN_SOUTH
            value = raw[value]
        try:
            out[name] = int(value, 0)
        except ValueError:
            pass
    return out


def table() -> dict[str, int]:
    return {**codes.ABS_CODES, **codes.KEY_CODES, "EV_SYN": codes.EV_SYN, "EV_KEY": codes.EV_KEY,
            "EV_ABS": codes.EV_ABS, "SYN_REPORT": codes.SYN_REPORT, "SYN_DROPPED": codes.SYN_DROPPED,
            "INPUT_PROP_ACCELEROMETER": codes.INPUT_PROP_ACCELEROMETER}


@pytest.mark.skipif(not HEADER.exists(), reason="no kernel headers (linux-libc-dev) on this machine")
def test_every_code_matches_the_kernel_header():
    defines = header_defines()
    for name, value in table().items():
        assert defines[name] == value, name


def test_every_code_matches_python_evdev():
    ecodes = pytest.importorskip("evdev.ecodes", reason="python-evdev not installed (pip install '.[gamepad]')")
    for name, value in table().items():
        assert getattr(ecodes, name) == value, name


def test_names_come_back_from_codes():
    assert codes.abs_name(codes.ABS_CODES["ABS_RY"]) == "ABS_RY"
    assert codes.key_name(codes.KEY_CODES["BTN_A"]) == "BTN_SOUTH"  # one button, its positional name
    assert codes.key_name(0x2FE).startswith("KEY_")
