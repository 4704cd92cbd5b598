"""Keyboard piloting: presses set a demand that ends promptly when the keys stop."""

from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.console.piloting import (
    AXIS_KEYS,
    FIRST_HOLD_S,
    REPEAT_HOLD_S,
    Demand,
    PilotInput,
    to_manual_control,
)


def held(pilot: PilotInput, key: str, start: float, end: float, *, delay: float = 0.5, rate_hz: float = 30.0):
    """A held key as a terminal reports it: one press, a repeat delay, then steady repeats."""
    pilot.press(key, start)
    last, t = start, start + delay
    while t <= end:
        pilot.press(key, t)
        last, t = t, t + 1.0 / rate_hz
    return last


def test_a_held_key_keeps_full_demand_through_the_terminal_repeat_delay():
    p = PilotInput(gain=1.0)
    held(p, "w", 0.0, 2.0, delay=0.6)
    for t in (0.0, 0.3, 0.59, 0.65, 1.0, 1.99):
        assert p.demand(t).forward == 1.0, t


def test_demand_returns_to_neutral_shortly_after_the_last_repeat():
    p = PilotInput(gain=1.0)
    last = held(p, "w", 0.0, 2.0)
    assert p.demand(last + REPEAT_HOLD_S - 0.01).forward == 1.0
    assert p.demand(last + REPEAT_HOLD_S + 0.01).forward == 0.0
    assert p.manual_control(last + 0.5) == to_manual_control(Demand())


def test_a_single_tap_lasts_the_first_hold_only():
    p = PilotInput(gain=1.0)
    p.press("d", 10.0)
    assert p.demand(10.0 + FIRST_HOLD_S - 0.01).yaw == 1.0
    assert p.demand(10.0 + FIRST_HOLD_S + 0.01).yaw == 0.0


def test_the_opposite_key_reverses_at_once():
    p = PilotInput(gain=1.0)
    held(p, "w", 0.0, 1.0)
    p.press("s", 1.01)
    assert p.demand(1.02).forward == -1.0


def test_all_stop_clears_every_axis_at_once():
    p = PilotInput(gain=1.0)
    for key in ("w", "a", "r"):
        p.press(key, 0.0)
    assert p.demand(0.1) == Demand(1.0, 1.0, -1.0)
    p.all_stop()
    assert p.demand(0.1).neutral


def test_gain_scales_the_demand_and_stays_in_range():
    p = PilotInput(gain=0.5)
    p.press("up", 0.0)
    assert p.manual_control(0.0).x == 500
    for _ in range(20):
        p.gain_up()
    assert p.gain == 1.0
    for _ in range(20):
        p.gain_down()
    assert p.gain == 0.1
    assert p.manual_control(0.0).x == 100


def test_manual_control_follows_ardusub_scaling():
    p = PilotInput(gain=1.0)
    p.press("r", 0.0)  # up
    p.press("right", 0.0)  # yaw to starboard
    mc = p.manual_control(0.1)
    assert (mc.x, mc.y, mc.z, mc.r) == (0, 0, 1000, 1000)
    p.press("f", 0.2)  # down
    p.press("s", 0.2)  # back
    mc = p.manual_control(0.3)
    assert (mc.x, mc.z) == (-1000, 0)
    assert to_manual_control(Demand()).z == 500


def test_keys_that_do_not_pilot_are_left_alone():
    p = PilotInput()
    assert not p.press("x", 0.0)
    assert not p.press("1", 0.0)
    assert p.demand(0.0).neutral


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(sorted(AXIS_KEYS) + ["space"]), st.floats(0, 0.2)), max_size=60),
       st.floats(0.1, 1.0))
def test_any_key_sequence_gives_valid_manual_control_and_ends_neutral(events, gain):
    p = PilotInput(gain=gain)
    t = 0.0
    for key, dt in events:
        t += dt
        if key == "space":
            p.all_stop()
        else:
            p.press(key, t)
        mc = p.manual_control(t)
        assert -1000 <= mc.x <= 1000 and -1000 <= mc.r <= 1000 and 0 <= mc.z <= 1000 and mc.y == 0
    assert p.demand(t + FIRST_HOLD_S + 0.01).neutral
