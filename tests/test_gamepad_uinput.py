"""A real virtual gamepad through /dev/uinput: the kernel's evdev device, python-evdev's reader.

Skipped, with the reason, where the machine has no /dev/uinput (containers, CI here) or no
python-evdev; everything it covers is also covered through recorded streams
(test_gamepad_service.py), this one proves the same against the kernel.
"""

from __future__ import annotations

import os
import time

import pytest

from rov_hil.console.gamepad.device import event_paths
from rov_hil.console.gamepad.mapping import load_mapping
from rov_hil.console.gamepad.service import Gamepad

evdev = pytest.importorskip("evdev", reason="python-evdev not installed (pip install '.[gamepad]')")
if not os.path.exists("/dev/uinput"):
    pytest.skip("no /dev/uinput on this machine (no uinput kernel module, or a container without it)",
                allow_module_level=True)
if not os.access("/dev/uinput", os.W_OK):
    pytest.skip("/dev/uinput is not writable by this user", allow_module_level=True)

from evdev import AbsInfo, UInput  # noqa: E402
from evdev import ecodes as e  # noqa: E402

NAME = "rov-hil test pad"
STICK = AbsInfo(value=0, min=-32768, max=32767, fuzz=16, flat=128, resolution=0)


def make_pad(**at: int) -> UInput:
    caps = {
        e.EV_KEY: [e.BTN_A, e.BTN_B, e.BTN_X, e.BTN_Y, e.BTN_SELECT, e.BTN_START, e.BTN_MODE, e.BTN_TL, e.BTN_TR],
        e.EV_ABS: [(c, STICK._replace(value=at.get(n, 0))) for n, c in
                   (("ABS_X", e.ABS_X), ("ABS_Y", e.ABS_Y), ("ABS_RX", e.ABS_RX), ("ABS_RY", e.ABS_RY))]
                  + [(e.ABS_HAT0X, AbsInfo(0, -1, 1, 0, 0, 0)), (e.ABS_HAT0Y, AbsInfo(0, -1, 1, 0, 0, 0))],
    }
    return UInput(caps, name=NAME)


def ours() -> list[str]:
    """Only our virtual pad: a developer's real gamepad must not join the test."""
    out = []
    for p in event_paths():
        try:
            if evdev.InputDevice(p).name == NAME:
                out.append(p)
        except OSError:
            pass
    return out


def until(cond, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


def test_a_virtual_pad_flies_unplugs_and_comes_back():
    lost_at: list[float] = []
    ui = make_pad()
    try:
        with Gamepad("auto", load_mapping(), lister=ours, rescan_s=0.1,
                     on_lost=lambda: lost_at.append(time.monotonic())) as pad:
            assert until(lambda: pad.status().state == "connected"), pad.status().detail
            ui.write(e.EV_ABS, e.ABS_RY, -32768)
            ui.write(e.EV_ABS, e.ABS_X, 16384)
            ui.syn()
            assert until(lambda: pad.demand().forward == 1.0)
            assert pad.demand().yaw == pytest.approx(load_mapping().axes["yaw"].shape(16384.5 / 32767.5), abs=1e-3)
            ui.write(e.EV_KEY, e.BTN_START, 1)
            ui.syn()
            got: list[str] = []
            assert until(lambda: got.extend(pad.take_actions()) or got == ["arm"])
            t_unplug = time.monotonic()
            ui.close()  # the kernel removes the device, as at an unplug
            assert until(lambda: bool(lost_at), 1.0)
            assert lost_at[0] - t_unplug < 0.05 and pad.demand().neutral and pad.status().state == "lost"
            ui = make_pad(ABS_Y=12000)  # back, with the left stick off centre
            assert until(lambda: pad.status().state == "connected", 3.0)
            assert pad.status().drift and pad.demand().neutral
    finally:
        ui.close()
