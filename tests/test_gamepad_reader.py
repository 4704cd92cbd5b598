"""Evdev events into the reader: frames, sticks through deadzone and expo, buttons, drift."""

import pytest
from gamepad_streams import Script, raw, xpad

from rov_hil.console.gamepad.codes import ABS_CODES as A
from rov_hil.console.gamepad.codes import EV_ABS, EV_KEY, EV_SYN, SYN_DROPPED, SYN_REPORT
from rov_hil.console.gamepad.codes import KEY_CODES as K
from rov_hil.console.gamepad.mapping import load_mapping, shape
from rov_hil.console.gamepad.reader import AxisRange, GamepadReader
from rov_hil.console.gamepad.replay import PipeSource, Recording

SYN = (EV_SYN, SYN_REPORT, 0)


def reader_for(rec: Recording) -> GamepadReader:
    src = PipeSource.from_recording(rec)
    try:
        values, keys = src.state()
        return GamepadReader(load_mapping(), src.ranges(), values, keys)
    finally:
        src.close()  # its pipe: hundreds of Hypothesis examples would otherwise use up the fds


def test_ranges_normalise_any_pad_alike():
    xbox, ds4 = AxisRange(-32768, 32767), AxisRange(0, 255)
    assert xbox.normalise(32767) == 1.0 and xbox.normalise(-32768) == -1.0
    assert abs(xbox.normalise(0)) < 1e-4 and abs(ds4.normalise(128) - ds4.normalise(127)) < 0.01
    assert ds4.normalise(0) == -1.0 and ds4.normalise(300) == 1.0


def test_a_frame_takes_effect_at_its_syn_report():
    r = reader_for(xpad())
    r.feed([(EV_ABS, A["ABS_RY"], raw(-1.0))])  # right stick pushed fully up: forward
    assert r.sticks().forward == 0.0  # not yet: the frame is still open
    r.feed([SYN])
    assert r.sticks().forward == 1.0


@pytest.mark.parametrize("fraction", [0.05, 0.2, 0.5, 0.8])
def test_sticks_map_through_deadzone_and_expo(fraction):
    m = load_mapping()
    r = reader_for(xpad())
    r.feed([(EV_ABS, A["ABS_Y"], raw(-fraction)), (EV_ABS, A["ABS_X"], raw(fraction)),
            (EV_ABS, A["ABS_RY"], raw(fraction)), (EV_ABS, A["ABS_RX"], raw(-fraction)), SYN])
    s = r.sticks()
    v, y, f, lat = (m.axes[n] for n in ("vertical", "yaw", "forward", "lateral"))
    assert s.vertical == pytest.approx(shape(fraction, v.deadzone, v.expo), abs=1e-4) and s.vertical >= 0  # up
    assert s.yaw == pytest.approx(shape(fraction, y.deadzone, y.expo), abs=1e-4)
    assert s.forward == pytest.approx(-shape(fraction, f.deadzone, f.expo), abs=1e-4)  # pulled back
    assert s.lateral == pytest.approx(-shape(fraction, lat.deadzone, lat.expo), abs=1e-4)
    if fraction < v.deadzone:
        assert s.neutral


def test_python_evdev_events_read_the_same_as_tuples():
    evdev = pytest.importorskip("evdev", reason="python-evdev not installed (pip install '.[gamepad]')")
    from evdev import ecodes as e

    events = [(e.EV_ABS, e.ABS_RY, raw(-0.6)), (e.EV_ABS, e.ABS_X, raw(0.4)), (e.EV_KEY, e.BTN_START, 1),
              (e.EV_SYN, e.SYN_REPORT, 0)]
    a, b = reader_for(xpad()), reader_for(xpad())
    got_a = a.feed(events)
    got_b = b.feed([evdev.InputEvent(1, 0, t, c, v) for t, c, v in events])
    assert got_a == got_b == ["arm"] and a.sticks() == b.sticks() and a.sticks().forward > 0.4


def test_buttons_act_on_the_press_only_and_the_hat_is_two_buttons():
    r = reader_for(xpad())
    assert r.feed([(EV_KEY, K["BTN_START"], 1), SYN]) == ["arm"]
    assert r.feed([(EV_ABS, A["ABS_RY"], raw(-0.5)), SYN]) == []  # still held: nothing again
    assert r.feed([(EV_KEY, K["BTN_START"], 0), SYN]) == []
    assert r.feed([(EV_KEY, K["BTN_START"], 1), (EV_KEY, K["BTN_X"], 1), SYN]) == ["arm", "mode ALT_HOLD"]
    assert r.feed([(EV_ABS, A["ABS_HAT0Y"], -1), SYN]) == ["gain_up"]  # D-pad up
    assert r.feed([(EV_ABS, A["ABS_HAT0Y"], -1), SYN]) == []
    assert r.feed([(EV_ABS, A["ABS_HAT0Y"], 1), SYN]) == ["gain_down"]  # straight to down
    assert r.feed([(EV_ABS, A["ABS_HAT0Y"], 0), SYN]) == []
    assert r.feed([(EV_KEY, K["BTN_A"], 1), SYN]) == []  # ArduSub leaves A unassigned


def test_syn_dropped_discards_to_the_next_report_and_asks_for_a_resync():
    r = reader_for(xpad())
    r.feed([(EV_ABS, A["ABS_RY"], raw(-1.0)), SYN])
    r.feed([(EV_SYN, SYN_DROPPED, 0), (EV_KEY, K["BTN_START"], 1), (EV_ABS, A["ABS_RY"], raw(0.0))])
    assert r.feed([SYN]) == [] and r.needs_resync
    assert r.sticks().forward == 1.0  # unchanged until the state is read back
    r.resync({A["ABS_RY"]: raw(0.0)}, {K["BTN_START"]})
    assert r.sticks().neutral and not r.needs_resync
    assert r.feed([(EV_KEY, K["BTN_START"], 0), SYN, (EV_KEY, K["BTN_START"], 1), SYN]) == ["arm"]


def test_a_stick_off_centre_at_start_is_reported_and_ignored_until_it_centres():
    r = reader_for(xpad(ABS_Y=raw(0.18)))  # left stick drifting down
    assert r.centre_required
    assert "vertical (ABS_Y) reads +0.18, deadzone 0.10" in r.off_centre
    assert r.sticks().neutral  # the drift does not dive the vehicle
    r.feed([(EV_ABS, A["ABS_RY"], raw(-1.0)), SYN])
    assert r.sticks().neutral  # and the pad is not trusted meanwhile
    r.feed([(EV_ABS, A["ABS_Y"], raw(0.02)), SYN])  # it centres, but the right stick is still pushed:
    assert r.centre_required and r.sticks().neutral  # no lurch forward when the pad takes over
    r.feed([(EV_ABS, A["ABS_RY"], raw(0.0)), SYN])  # every stick centred: in control
    assert not r.centre_required and r.off_centre is None
    r.feed([(EV_ABS, A["ABS_RY"], raw(-1.0)), SYN])
    assert r.sticks().forward == 1.0


def test_drift_inside_the_deadzone_is_fine():
    r = reader_for(xpad(ABS_Y=raw(0.06), ABS_RX=raw(-0.09)))
    assert not r.centre_required and r.off_centre is None


def test_all_stop_ignores_a_deflected_stick_until_it_is_let_go():
    r = reader_for(xpad())
    r.feed([(EV_ABS, A["ABS_RY"], raw(-1.0)), SYN])
    r.require_centre()
    assert r.sticks().neutral
    r.feed([(EV_ABS, A["ABS_RY"], raw(-0.9)), SYN])
    assert r.sticks().neutral
    r.feed([(EV_ABS, A["ABS_RY"], raw(0.0)), SYN, (EV_ABS, A["ABS_RY"], raw(-0.5)), SYN])
    assert r.sticks().forward > 0.2


def test_a_device_without_the_mapped_sticks_is_refused():
    with pytest.raises(ValueError, match="no ABS_RY"):
        GamepadReader(load_mapping(), {A["ABS_X"]: AxisRange(0, 255), A["ABS_Y"]: AxisRange(0, 255),
                                       A["ABS_RX"]: AxisRange(0, 255)})


def test_recordings_round_trip(tmp_path):
    rec = xpad()
    Script(rec).at(0.1).abs("ABS_RY", raw(-0.5)).syn().at(0.3).unplug().at(0.5).replug()
    rec.save(tmp_path / "pad.jsonl")
    back = Recording.load(tmp_path / "pad.jsonl")
    assert back.axes == rec.axes and back.keys == rec.keys and back.name == rec.name
    assert [tuple(e) for e in back.events] == rec.events


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rov_hil.console.gamepad.mapping import ACTIONS  # noqa: E402

STICKS = ("ABS_X", "ABS_Y", "ABS_RX", "ABS_RY")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(STICKS), st.floats(-0.099, 0.099)), min_size=1, max_size=80))
def test_a_stick_trembling_inside_its_deadzone_asks_for_nothing(jitter):
    """A real stick never rests exactly at centre; inside the deadzone it must not make the
    relays chatter."""
    r = reader_for(xpad())
    for name, frac in jitter:
        r.feed([(EV_ABS, A[name], raw(frac)), SYN])
        assert r.sticks().neutral


EVENT = st.one_of(
    st.tuples(st.just(EV_ABS), st.integers(0, 0x3F), st.integers(-(2 ** 31), 2 ** 31 - 1)),
    st.tuples(st.just(EV_KEY), st.integers(0x100, 0x2FF), st.integers(0, 2)),
    st.tuples(st.just(EV_SYN), st.sampled_from([SYN_REPORT, SYN_DROPPED, 1, 2]), st.integers(0, 1)),
    st.tuples(st.integers(0, 0x1F), st.integers(0, 0x2FF), st.integers(-5, 5)),  # other event types
)


@settings(max_examples=300, deadline=None)
@given(st.lists(EVENT, max_size=120))
def test_any_event_stream_keeps_the_demand_in_range_and_acts_only_on_mapped_buttons(events):
    r = reader_for(xpad())
    for i in range(0, len(events), 7):
        actions = r.feed(events[i:i + 7])
        assert all(a in ACTIONS for a in actions)
        if r.needs_resync:
            r.resync({}, set())
        s = r.sticks()
        assert all(-1.0 <= v <= 1.0 for v in (s.forward, s.lateral, s.vertical, s.yaw))
