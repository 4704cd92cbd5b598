"""The gamepad mapping file: ArduSub's layout by default, deadzone and expo, one-line errors."""

import importlib.util
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.console.gamepad.codes import ABS_CODES, EV_ABS, EV_KEY, KEY_CODES
from rov_hil.console.gamepad.mapping import MappingError, load_mapping, parse_mapping, shape


def test_the_default_follows_ardusub():
    m = load_mapping()
    # left stick: vertical (up = ascend, evdev's up is negative) and yaw; right stick: forward, lateral
    assert (m.axes["vertical"].source, m.axes["vertical"].invert) == ("ABS_Y", True)
    assert (m.axes["yaw"].source, m.axes["yaw"].invert) == ("ABS_X", False)
    assert (m.axes["forward"].source, m.axes["forward"].invert) == ("ABS_RY", True)
    assert m.axes["lateral"].source == "ABS_RX"
    # ArduSub's default buttons: 6 Start arm, 4 Back disarm, 1 B manual, 2 X depth hold, 3 Y stabilize,
    # 11/12 D-pad up/down gain
    actions = {b.control: b.action for b in m.buttons}
    assert actions["BTN_START"] == "arm" and actions["BTN_SELECT"] == "disarm"
    assert actions["BTN_B"] == "mode MANUAL" and actions["BTN_X"] == "mode ALT_HOLD"
    assert actions["BTN_Y"] == "mode STABILIZE"
    assert actions["ABS_HAT0Y-"] == "gain_up" and actions["ABS_HAT0Y+"] == "gain_down"
    assert m.button_for(EV_ABS, ABS_CODES["ABS_HAT0Y"], -1).action == "gain_up"
    assert m.button_for(EV_KEY, KEY_CODES["BTN_START"]).action == "arm"


def test_deadzone_and_expo_shape_the_stick():
    assert shape(0.05, 0.1, 0.0) == 0.0
    assert shape(-0.1, 0.1, 0.5) == 0.0
    assert shape(0.55, 0.1, 0.0) == pytest.approx(0.5)  # rescaled from the deadzone's edge: no jump
    assert shape(1.0, 0.1, 0.7) == 1.0 and shape(-1.0, 0.1, 0.7) == -1.0
    assert shape(0.55, 0.1, 1.0) == pytest.approx(0.125)  # cubic
    assert shape(0.55, 0.1, 0.3) == pytest.approx(0.7 * 0.5 + 0.3 * 0.125)
    assert shape(2.0, 0.1, 0.3) == 1.0 and shape(math.nan, 0.1, 0.3) == 0.0


@settings(max_examples=300, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(0, 0.49), st.floats(0, 1))
def test_shaping_is_odd_monotonic_and_bounded(a, b, dz, expo):
    ya, yb = shape(a, dz, expo), shape(b, dz, expo)
    assert -1.0 <= ya <= 1.0
    assert shape(-a, dz, expo) == -ya
    if a <= b:
        assert ya <= yb + 1e-12
    if abs(a) > dz:
        assert abs(ya) <= abs(a) + 1e-12  # expo never amplifies: finer, not jumpier


def test_a_users_file_loads(tmp_path):
    p = tmp_path / "pad.toml"
    p.write_text('[axes.forward]\nsource = "ABS_Y"\ninvert = true\ndeadzone = 0.05\nexpo = 0\n'
                 '[buttons]\nBTN_A = "arm_toggle"\n"ABS_HAT0X+" = "mode AUTO"\n')
    m = load_mapping(p)
    assert list(m.axes) == ["forward"] and m.axes["forward"].deadzone == 0.05
    assert m.button_for(EV_ABS, ABS_CODES["ABS_HAT0X"], 1).action == "mode AUTO"
    assert str(p) in m.source


@pytest.mark.parametrize("text, says", [
    ("[axes.forward\n", "not valid TOML"),
    ("[axes.surge]\nsource = 'ABS_Y'\n", "axes.surge: unknown demand"),
    ("[axes.forward]\nsource = 'ABS_Q'\n", "axes.forward.source: 'ABS_Q' is not a stick axis"),
    ("[axes.forward]\nsource = 'ABS_HAT0Y'\n", "not a stick axis"),
    ("[axes.forward]\ninvert = true\n", "axes.forward.source: missing"),
    ("[axes.forward]\nsource = 'ABS_Y'\ndeadzone = 0.7\n", "axes.forward.deadzone: 0.7 out of range"),
    ("[axes.forward]\nsource = 'ABS_Y'\nexpo = -0.1\n", "axes.forward.expo: -0.1 out of range"),
    ("[axes.forward]\nsource = 'ABS_Y'\nexpo = 'soft'\n", "axes.forward.expo: must be a number"),
    ("[axes.forward]\nsource = 'ABS_Y'\ninvert = 1\n", "axes.forward.invert: must be true or false"),
    ("[axes.forward]\nsource = 'ABS_Y'\ndeadband = 0.1\n", "axes.forward.deadband: unknown key"),
    ("[axes.forward]\nsource = 'ABS_Y'\n[axes.yaw]\nsource = 'ABS_Y'\n", "'ABS_Y' already drives axes.forward"),
    ("[axes.forward]\nsource = 'ABS_Y'\n[buttons]\nBTN_START = 'launch'\n", "buttons.BTN_START: unknown action"),
    ("[axes.forward]\nsource = 'ABS_Y'\n[buttons]\nBTN_FOO = 'arm'\n", "buttons.BTN_FOO: not a button"),
    ("[axes.forward]\nsource = 'ABS_Y'\n[buttons]\nBTN_A = 'arm'\nBTN_SOUTH = 'disarm'\n",
     "buttons.BTN_SOUTH: the same button as buttons.BTN_A"),
    ("[axis.forward]\nsource = 'ABS_Y'\n", "axis: unknown table"),
    ("[buttons]\nBTN_A = 'arm'\n", "axes: no axes mapped"),
])
def test_every_mistake_is_one_line_naming_the_key(text, says):
    with pytest.raises(MappingError) as err:
        parse_mapping(text, "gamepad mapping my.toml")
    msg = str(err.value)
    assert says in msg and msg.startswith("gamepad mapping my.toml: ") and "\n" not in msg


def test_a_missing_file_is_one_line(tmp_path):
    with pytest.raises(MappingError, match=r"nope\.toml: no such file$"):
        load_mapping(tmp_path / "nope.toml")


def test_the_setup_tool_prints_the_mapping_and_checks_a_file(tmp_path, capsys):
    from rov_hil.console.gamepad.__main__ import main

    assert main(["mapping"]) == 0
    printed = capsys.readouterr().out
    mine = tmp_path / "mine.toml"
    mine.write_text(printed.replace("expo = 0.3", "expo = 0.5", 1))
    assert main(["check", str(mine)]) == 0
    assert "OK: vertical <- ABS_Y" in capsys.readouterr().out
    mine.write_text(printed.replace('"mode MANUAL"', '"mode TURBO"'))
    assert main(["check", str(mine)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"gamepad mapping {mine}: buttons.BTN_B: unknown action 'mode TURBO'") and "\n" not in err


def test_the_setup_tool_says_what_it_cannot_do(tmp_path, capsys, monkeypatch):
    import rov_hil.console.gamepad.__main__ as tool

    monkeypatch.setattr(tool, "evdev_available", lambda: False)
    assert tool.main(["list"]) == 2
    assert (
        capsys.readouterr().err.strip()
        == "gamepad: gamepad support needs python-evdev: pip install 'rov-hil[gamepad]' (or pip install evdev)"
    )
    monkeypatch.setattr(tool, "evdev_available", lambda: True)
    monkeypatch.setattr(tool, "event_paths", list)
    assert tool.main(["list"]) == 1 and "no input devices under /dev/input" in capsys.readouterr().out
    if importlib.util.find_spec("evdev") is not None:  # recording opens the device through evdev
        assert tool.main(["record", str(tmp_path / "event99"), str(tmp_path / "out.jsonl")]) == 2
        assert capsys.readouterr().err.strip() == f"gamepad: {tmp_path / 'event99'}: no such device"
