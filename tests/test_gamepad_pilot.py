"""The keyboard and the gamepad together: one MANUAL_CONTROL, proportional, keys override."""

from __future__ import annotations

import time

import pytest
from gamepad_streams import raw, xpad

from rov_hil.console.gamepad.codes import ABS_CODES as A
from rov_hil.console.gamepad.codes import EV_ABS
from rov_hil.console.gamepad.mapping import load_mapping
from rov_hil.console.gamepad.pilot import PadPilot
from rov_hil.console.gamepad.replay import DeviceDirectory, PipeSource
from rov_hil.console.gamepad.service import Gamepad

PAD = "/dev/input/event7"


def until(cond, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


@pytest.fixture
def pad():
    d = DeviceDirectory()
    src = d.plug(PipeSource.from_recording(xpad(), PAD))
    g = Gamepad(PAD, load_mapping(), lister=d.lister, opener=d.opener, rescan_s=0.05).start()
    assert until(lambda: g.status().state == "connected")
    yield g, src, d
    g.stop()


def test_a_partial_stick_goes_out_proportional_and_unquantised(pad):
    g, src, _ = pad
    p = PadPilot(g, gain=0.5)
    m = load_mapping()
    src.frame((EV_ABS, A["ABS_RY"], raw(-0.6)), (EV_ABS, A["ABS_Y"], raw(-0.4)), (EV_ABS, A["ABS_X"], raw(-0.3)))
    assert until(lambda: p.sticks().forward > 0)
    mc = p.manual_control(0.0)
    assert mc.x == round(1000 * 0.5 * m.axes["forward"].shape(-0.6))  # about 230: a part demand, not 0 or 500
    assert 0 < mc.x < 500
    assert mc.z == 500 + round(500 * 0.5 * m.axes["vertical"].shape(-0.4))  # up
    assert mc.z > 500
    assert mc.r == round(1000 * 0.5 * m.axes["yaw"].shape(-0.3)) and mc.r < 0  # to port


def test_lateral_goes_out_as_y_though_the_vehicle_has_no_lateral_thruster(pad):
    g, src, _ = pad
    p = PadPilot(g, gain=1.0)
    src.frame((EV_ABS, A["ABS_RX"], raw(1.0)))
    assert until(lambda: p.manual_control(0.0).y == 1000)


def test_a_held_key_overrides_its_axis_and_the_stick_keeps_the_others(pad):
    g, src, _ = pad
    p = PadPilot(g, gain=0.5)
    src.frame((EV_ABS, A["ABS_RY"], raw(-1.0)), (EV_ABS, A["ABS_X"], raw(1.0)))
    assert until(lambda: p.sticks().forward == 1.0)
    p.press("s", 10.0)  # back, on the keyboard
    mc = p.manual_control(10.1)
    assert (mc.x, mc.r) == (-500, 500)  # keys: full back at gain; stick: full yaw at gain
    d = p.demands(10.1)
    assert d.keys[0] == -0.5 and d.sticks[0] == 0.5 and d.sent[0] == -0.5
    assert p.manual_control(12.0).x == 500  # key released: the stick again


def test_the_gain_scales_keys_and_sticks_alike(pad):
    g, src, _ = pad
    p = PadPilot(g, gain=0.5)
    src.frame((EV_ABS, A["ABS_RY"], raw(-1.0)))
    assert until(lambda: p.manual_control(0.0).x == 500)
    p.gain_up()
    assert p.manual_control(0.0).x == 600


def test_all_stop_holds_the_sticks_until_they_are_let_go(pad):
    g, src, _ = pad
    p = PadPilot(g, gain=1.0)
    src.frame((EV_ABS, A["ABS_RY"], raw(-1.0)))
    assert until(lambda: p.manual_control(0.0).x == 1000)
    p.all_stop()
    assert p.manual_control(0.0).x == 0
    src.frame((EV_ABS, A["ABS_RY"], raw(-0.8)))
    time.sleep(0.1)
    assert p.manual_control(0.0).x == 0
    src.frame((EV_ABS, A["ABS_RY"], raw(0.0)))
    src.frame((EV_ABS, A["ABS_RY"], raw(-0.8)))
    assert until(lambda: p.manual_control(0.0).x > 500)


def test_losing_the_pad_asks_for_an_immediate_neutral(pad):
    g, src, d = pad
    p = PadPilot(g, gain=1.0)
    src.frame((EV_ABS, A["ABS_RY"], raw(-1.0)))
    assert until(lambda: p.manual_control(0.0).x == 1000)
    assert not p.take_urgent()
    d.unplug(PAD)
    assert until(p.take_urgent, 0.05)
    assert p.manual_control(0.0).x == 0 and not p.take_urgent()  # once


def test_without_a_pad_it_is_the_keyboard_alone():
    p = PadPilot(None, gain=0.5)
    p.press("w", 0.0)
    assert p.manual_control(0.1).x == 500 and p.manual_control(0.1).y == 0
    assert p.manual_control(5.0).x == 0
