"""The gamepad service: recorded streams played through pipes into the same thread, reader and
discovery a real device goes through; unplug, re-plug, drift, and the reasons it gives."""

from __future__ import annotations

import threading
import time

import pytest
from gamepad_streams import Script, raw, xpad, xpad_axes

from rov_hil.console.gamepad.codes import ABS_CODES as A
from rov_hil.console.gamepad.device import GamepadUnavailable, open_gamepad
from rov_hil.console.gamepad.mapping import load_mapping
from rov_hil.console.gamepad.replay import DeviceDirectory, PipeSource, play
from rov_hil.console.gamepad.service import Gamepad

PAD = "/dev/input/event7"


def until(cond, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


class Motion(PipeSource):
    def is_accelerometer(self) -> bool:
        return True


def test_auto_takes_the_first_device_with_two_sticks():
    d = DeviceDirectory()
    d.plug(PipeSource("Touchpad", {A["ABS_X"]: (0, 1000, 0, 500), A["ABS_Y"]: (0, 1000, 0, 500)}, (0x145,),
                      "/dev/input/event2"))
    d.plug(Motion("Wireless Controller Motion Sensors", xpad_axes(), (), "/dev/input/event3"))
    d.plug(PipeSource("Keyboard", {}, (30, 31), "/dev/input/event4"))
    d.plug(PipeSource.from_recording(xpad(), "/dev/input/event9"))
    src = open_gamepad("auto", load_mapping(), lister=d.lister, opener=d.opener)
    assert src.path == "/dev/input/event9" and src.name == "Microsoft X-Box 360 pad"


def test_auto_without_a_pad_says_why_and_mentions_permissions():
    d = DeviceDirectory()
    d.plug(PipeSource("Keyboard", {}, (30,), "/dev/input/event0"))

    def opener(path):
        if path.endswith("event1"):
            raise PermissionError(13, "Permission denied", path)
        return d.opener(path)

    with pytest.raises(GamepadUnavailable, match=r"no gamepad found .*1 input device\(s\) could not be opened: "
                                                 r"permission denied \(join the 'input' group"):
        open_gamepad("auto", load_mapping(), lister=lambda: d.lister() + ["/dev/input/event1"], opener=opener)


def test_a_named_device_that_is_missing_or_not_a_pad_is_one_line():
    d = DeviceDirectory()
    d.plug(PipeSource("Keyboard", {}, (30,), "/dev/input/event0"))
    with pytest.raises(GamepadUnavailable, match=r"^/dev/input/event5: no such device"):
        open_gamepad("/dev/input/event5", load_mapping(), lister=d.lister, opener=d.opener)
    with pytest.raises(GamepadUnavailable, match=r"^/dev/input/event0 \(Keyboard\) cannot fly this mapping: no ABS_Y"):
        open_gamepad("/dev/input/event0", load_mapping(), lister=d.lister, opener=d.opener)


def test_a_recorded_stream_drives_the_sticks_and_buttons():
    rec = xpad()
    (Script(rec).at(0.05).abs("ABS_RY", raw(-1.0)).abs("ABS_X", raw(0.5)).syn()
     .at(0.10).key("BTN_START", 1).syn().at(0.12).key("BTN_START", 0).syn()
     .at(0.15).abs("ABS_HAT0Y", -1).syn().at(0.17).abs("ABS_HAT0Y", 0).syn())
    d = DeviceDirectory()
    stop = threading.Event()
    with Gamepad(PAD, load_mapping(), lister=d.lister, opener=d.opener) as pad:
        th = play(rec, d, PAD, stop=stop)
        assert until(lambda: pad.status().state == "connected")
        th.join(2.0)
        assert until(lambda: pad.demand().forward == 1.0)
        assert pad.demand().yaw == pytest.approx(load_mapping().axes["yaw"].shape(0.5), abs=1e-3)
        events = [t for _, t in pad.take_events()]
        assert any(t.startswith("gamepad connected: Microsoft X-Box 360 pad") for t in events)
    stop.set()


def test_buttons_come_out_once_each_in_order():
    rec = xpad()
    Script(rec).at(0.02).key("BTN_START", 1).syn().at(0.04).key("BTN_START", 0).syn().at(0.06).abs(
        "ABS_HAT0Y", -1
    ).syn()
    d = DeviceDirectory()
    with Gamepad(PAD, load_mapping(), lister=d.lister, opener=d.opener) as pad:
        play(rec, d, PAD).join(2.0)
        got: list[str] = []
        assert until(lambda: got.extend(pad.take_actions()) or len(got) >= 2)
        time.sleep(0.1)
        got += pad.take_actions()
        assert got == ["arm", "gain_up"]


def test_unplug_goes_neutral_at_once_and_a_replug_is_picked_up():
    rec = xpad()
    Script(rec).at(0.05).abs("ABS_RY", raw(-1.0)).syn()
    d = DeviceDirectory()
    lost_at: list[float] = []
    pad = Gamepad(
        PAD,
        load_mapping(),
        lister=d.lister,
        opener=d.opener,
        rescan_s=0.1,
        on_lost=lambda: lost_at.append(time.monotonic()),
    )
    with pad:
        play(rec, d, PAD).join(2.0)
        assert until(lambda: pad.demand().forward == 1.0)
        t_unplug = time.monotonic()
        d.unplug(PAD)  # the pipe's end: the read fails as a vanished device's does
        assert until(lambda: bool(lost_at), 1.0)
        assert lost_at[0] - t_unplug < 0.05  # well inside one MANUAL_CONTROL period (50 ms)
        assert pad.demand().neutral
        st = pad.status()
        assert st.state == "lost" and st.name == "Microsoft X-Box 360 pad" and "unplugged" in st.detail
        assert any(t.startswith("GAMEPAD LOST") for _, t in pad.take_events())
        time.sleep(0.3)
        assert pad.status().state == "lost"  # still looking, still lost

        replug = d.plug(PipeSource.from_recording(xpad(), PAD))  # back, sticks centred
        assert until(lambda: pad.status().state == "connected")
        assert pad.status().connections == 2 and not pad.status().drift
        assert any(t.startswith("gamepad back") for _, t in pad.take_events())
        replug.frame((3, A["ABS_RY"], raw(-0.6)))
        assert until(lambda: pad.demand().forward > 0.3)


def test_a_pad_plugged_in_with_a_stick_off_centre_is_reported_and_stays_neutral():
    d = DeviceDirectory()
    with Gamepad(PAD, load_mapping(), lister=d.lister, opener=d.opener, rescan_s=0.05) as pad:
        src = d.plug(PipeSource.from_recording(xpad(ABS_RY=raw(-0.3)), PAD))
        assert until(lambda: pad.status().state == "connected")
        st = pad.status()
        assert st.drift and "forward (ABS_RY) reads -0.30" in st.off_centre
        assert pad.demand().neutral
        warnings = [t for _, t in pad.take_events() if "not centred" in t]
        assert warnings and "arming refused" in warnings[0]
        src.frame((3, A["ABS_RY"], raw(0.0)))
        assert until(lambda: not pad.status().drift)
        assert any("sticks centred" in t for _, t in pad.take_events())
        src.frame((3, A["ABS_RY"], raw(-1.0)))
        assert until(lambda: pad.demand().forward == 1.0)


def test_a_path_that_is_not_there_yet_is_waited_for():
    d = DeviceDirectory()
    with Gamepad(PAD, load_mapping(), lister=d.lister, opener=d.opener, rescan_s=0.05) as pad:
        assert until(lambda: "no such device" in pad.status().detail)
        assert pad.status().state == "searching" and pad.demand().neutral
        d.plug(PipeSource.from_recording(xpad(), PAD))
        assert until(lambda: pad.status().state == "connected")


def test_a_recording_with_an_unplug_and_a_replug_plays_through_the_service():
    rec = xpad()
    (
        Script(rec)
        .at(0.05)
        .abs("ABS_RY", raw(-1.0))
        .syn()
        .at(0.25)
        .unplug()
        .at(0.30)
        .replug()
        .at(0.35)
        .abs("ABS_RY", raw(-0.5))
        .syn()
    )
    d = DeviceDirectory()
    seen: list[tuple[str, float]] = []
    with Gamepad(PAD, load_mapping(), lister=d.lister, opener=d.opener, rescan_s=0.05) as pad:
        th = play(rec, d, PAD)
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:
            point = (pad.status().state, round(pad.demand().forward, 2))
            if not seen or seen[-1] != point:
                seen.append(point)
            if not th.is_alive() and point[0] == "connected" and 0 < point[1] < 1:
                break  # played to the end, and the last frame arrived
            time.sleep(0.005)
        states = [s for s, _ in seen]
        assert "lost" in states and states[-1] == "connected"
        assert ("connected", 1.0) in seen
        assert all(f == 0.0 for s, f in seen if s == "lost")  # neutral all the while it was gone
        assert seen[-1][1] == pytest.approx(load_mapping().axes["forward"].shape(-0.5), abs=0.01)
        assert pad.status().connections == 2


def test_auto_does_not_reopen_devices_it_has_seen_are_not_pads(tmp_path):
    node = tmp_path / "event0"
    node.write_text("")  # a node with an identity (inode) to remember it by
    opened: list[str] = []

    def opener(path):
        opened.append(path)
        return PipeSource("Keyboard", {}, (30,), path)

    not_pads: dict = {}
    for _ in range(3):
        with pytest.raises(GamepadUnavailable):
            open_gamepad("auto", load_mapping(), lister=lambda: [str(node)], opener=opener, not_pads=not_pads)
    assert opened == [str(node)]
    node.unlink()
    node.write_text("")  # a new device on the same path: looked at again
    with pytest.raises(GamepadUnavailable):
        open_gamepad("auto", load_mapping(), lister=lambda: [str(node)], opener=opener, not_pads=not_pads)
    assert len(opened) == 2
