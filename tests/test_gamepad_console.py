"""The console flown with a gamepad against the emulated firmware over a real pty.

The pad is a recorded Xbox-style stream played through a pipe into the same gamepad service a
device feeds (rov_hil.console.gamepad.replay); the console is built as `hil run` builds it and
driven with Textual's Pilot; what went over the wire is read from the real VehicleLink. The
proportional-demand test runs on both targets: the Python firmware and the C++ firmware on
the emulated board, each turning a part demand into relay states with its own relay logic.
"""

from __future__ import annotations

import asyncio
import time

import pytest
from gamepad_streams import raw, xpad
from test_console_firmware import SIZE, Spy, screen_text, until

from rov_hil.console.app import build_app
from rov_hil.console.gamepad.codes import ABS_CODES as A
from rov_hil.console.gamepad.codes import EV_ABS, EV_KEY
from rov_hil.console.gamepad.codes import KEY_CODES as K
from rov_hil.console.gamepad.mapping import load_mapping
from rov_hil.console.gamepad.replay import DeviceDirectory, PipeSource
from rov_hil.console.gamepad.service import Gamepad
from rov_hil.console.screens.confirm import ConfirmScreen
from rov_hil.console.widgets import StatusPanel
from rov_hil.console.widgets.gamepad_banner import GamepadBanner
from rov_hil.console.widgets.sticks import StickPanel
from rov_hil.link.pty_pair import SimVehicle
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.telemetry import ManualControl

PAD = "/dev/input/by-id/usb-Microsoft_X-Box_360_pad-event-joystick"
PERIOD_S = 0.05  # the console's MANUAL_CONTROL period (20 Hz)


@pytest.fixture
def vehicle_link(tmp_path):
    with SimVehicle(speed=1.0) as sim:
        link = VehicleLink.open(sim.path, sim.baud, tlog=tmp_path / "flight.tlog")
        try:
            yield sim, link
        finally:
            link.close()


class Rig:
    """The console over the emulated firmware, with a gamepad on a recorded-stream device."""

    def __init__(self, link, *, plugged: bool = True, **at_start: int) -> None:
        self.spy = Spy(link)
        self.devices = DeviceDirectory()
        self.src = self.devices.plug(PipeSource.from_recording(xpad(**at_start), PAD)) if plugged else None
        self.lost_at: list[float] = []  # when the service saw the pad vanish
        self.pad = Gamepad(PAD, load_mapping(), lister=self.devices.lister, opener=self.devices.opener, rescan_s=0.1,
                           on_lost=lambda: self.lost_at.append(time.monotonic()))
        self.app = build_app(link, gamepad=self.pad)

    def stick(self, **values: float) -> None:
        """Stick deflections, -1..1 as evdev reads them (up and left negative), in one frame."""
        self.src.frame(*[(EV_ABS, A[n], raw(v)) for n, v in values.items()])

    def button(self, name: str) -> None:
        self.src.frame((EV_KEY, K[name], 1))
        self.src.frame((EV_KEY, K[name], 0))

    def hat(self, name: str, value: int) -> None:
        self.src.frame((EV_ABS, A[name], value))
        self.src.frame((EV_ABS, A[name], 0))

    def replug(self, **at_start: int) -> None:
        self.src = self.devices.plug(PipeSource.from_recording(xpad(**at_start), PAD))

    def manual(self, since: float = 0.0) -> list[tuple[float, ManualControl]]:
        return self.spy.manual(since)


def run(coro) -> None:
    asyncio.run(coro)


async def arm_with_the_pad(pilot, rig: Rig) -> None:
    status = rig.app.screen.query_one(StatusPanel)
    rig.button("BTN_START")
    assert await until(pilot, lambda: isinstance(rig.app.screen, ConfirmScreen), 2.0)
    assert await until(pilot, lambda: "ARM the thrusters?" in screen_text(rig.app), 1.0)
    assert "On the gamepad: Start (BTN_START) again confirms." in screen_text(rig.app)
    rig.button("BTN_START")  # the same button again confirms
    assert await until(pilot, lambda: status.armed, 3.0)


def test_a_partial_stick_goes_out_proportional_and_the_firmware_switches_the_relays(target):
    with target.link(speed=1.0) as (vehicle, link):
        _partial_stick(link)


def _partial_stick(link) -> None:
    rig = Rig(link)
    m = load_mapping()

    async def scenario():
        async with rig.app.run_test(size=SIZE) as pilot:
            status = rig.app.screen.query_one(StatusPanel)
            assert await until(pilot, lambda: status.heard and rig.pad.status().state == "connected")
            await arm_with_the_pad(pilot, rig)
            t0 = time.monotonic()
            rig.stick(ABS_RY=-0.7)  # right stick 70 % up: forward
            want = round(1000 * 0.5 * m.axes["forward"].shape(-0.7))  # gain 0.5: about 278 of 1000
            assert await until(pilot, lambda: any(mc.x == want for _, mc in rig.manual(t0)), 2.0)
            await pilot.pause(2.0)
            sent = [mc for t, mc in rig.manual(t0 + 0.2)]
            assert sent and all(mc.x == want and mc.z == 500 and mc.r == 0 for mc in sent)
            # the firmware's relay logic makes the part demand: both main relays forward part of the time
            levels = [lv[:2] for t, lv in rig.spy.servo if t > t0 + 0.3]
            assert (1, 1) in levels and (0, 0) in levels
            panel = rig.app.screen.query_one(StickPanel)
            assert panel.sticks[0] == pytest.approx(want / 1000, abs=0.01) and panel.sent[0] == panel.sticks[0]
            assert panel.keys[0] == 0 and panel.pad_state == "connected"
            assert "Microsoft X-Box 360 pad" in screen_text(rig.app)

    run(scenario())


def test_manual_control_goes_out_at_a_steady_rate_with_the_pad_in_use(vehicle_link):
    sim, link = vehicle_link
    rig = Rig(link)

    async def scenario():
        async with rig.app.run_test(size=SIZE) as pilot:
            assert await until(pilot, lambda: rig.pad.status().state == "connected")
            t0 = time.monotonic()
            for i in range(20):  # the pilot working the sticks
                rig.stick(ABS_RY=-0.5 + 0.05 * (i % 5), ABS_X=0.3)
                await pilot.pause(0.1)
            times = [t for t, _ in rig.manual(t0)]
            span = times[-1] - times[0]
            gaps = [b - a for a, b in zip(times, times[1:])]
            # 20 Hz; a shared, loaded machine may drop a slot now and then, never many
            assert 0.7 / PERIOD_S <= len(times) / span <= 1.1 / PERIOD_S
            assert sorted(gaps)[len(gaps) // 2] == pytest.approx(PERIOD_S, rel=0.2)  # the typical gap is one period
            assert max(gaps) < 1.0  # far inside the vehicle's pilot-input failsafe (FS_PILOT_TIMEOUT 3 s)

    run(scenario())


def test_unplugging_sends_neutral_within_a_period_shows_a_banner_and_a_replug_takes_over(vehicle_link):
    sim, link = vehicle_link
    rig = Rig(link)

    async def scenario():
        async with rig.app.run_test(size=SIZE) as pilot:
            banner = rig.app.screen.query_one(GamepadBanner)
            assert await until(pilot, lambda: rig.pad.status().state == "connected")
            assert banner.styles.display == "none"
            rig.stick(ABS_RY=-1.0)
            assert await until(pilot, lambda: any(mc.x == 500 for _, mc in rig.manual()), 2.0)
            t_unplug = time.monotonic()
            rig.devices.unplug(PAD)
            assert await until(pilot, lambda: any(mc.x == 0 for _, mc in rig.manual(t_unplug)), 1.0)
            assert rig.lost_at and rig.lost_at[0] - t_unplug < PERIOD_S  # the read fails at once
            after = rig.manual(rig.lost_at[0])
            assert after[0][0] - rig.lost_at[0] < PERIOD_S  # neutral at once, not at the next period
            assert all(mc.x == 0 for _, mc in after)
            assert await until(pilot, lambda: banner.has_class("-lost"), 1.0)
            assert banner.styles.display == "block"
            text = screen_text(rig.app)
            assert "GAMEPAD LOST" in text and "Microsoft X-Box 360 pad" in text
            assert any(m.text.startswith("GAMEPAD LOST") for m in rig.app.state.snapshot().messages)

            rig.replug()
            assert await until(pilot, lambda: rig.pad.status().state == "connected", 2.0)
            assert await until(pilot, lambda: not banner.has_class("-lost"), 1.0)
            t_back = time.monotonic()
            rig.stick(ABS_RY=-1.0)
            assert await until(pilot, lambda: any(mc.x == 500 for _, mc in rig.manual(t_back)), 2.0)
            assert any(m.text.startswith("gamepad back") for m in rig.app.state.snapshot().messages)

    run(scenario())


def test_a_stick_that_does_not_centre_is_reported_and_arming_is_refused(vehicle_link):
    sim, link = vehicle_link
    rig = Rig(link, ABS_Y=raw(0.25))  # the left stick reads a quarter down at rest

    async def scenario():
        async with rig.app.run_test(size=SIZE) as pilot:
            status = rig.app.screen.query_one(StatusPanel)
            banner = rig.app.screen.query_one(GamepadBanner)
            assert await until(pilot, lambda: status.heard and banner.has_class("-drift"), 3.0)
            assert "NOT CENTRED" in screen_text(rig.app) and "vertical (ABS_Y)" in screen_text(rig.app)
            t0 = time.monotonic()
            await pilot.pause(0.5)
            assert all(mc.z == 500 for _, mc in rig.manual(t0))  # the drift does not dive the vehicle
            await pilot.press("A")  # the keyboard's arm
            await pilot.pause(0.3)
            assert not isinstance(rig.app.screen, ConfirmScreen)
            rig.button("BTN_START")  # and the pad's
            await pilot.pause(0.5)
            assert not isinstance(rig.app.screen, ConfirmScreen) and not status.armed
            texts = [m.text for m in rig.app.state.snapshot().messages]
            assert any("arming refused" in t and "not centred" in t for t in texts)
            rig.stick(ABS_Y=0.0)  # centred: the pad is in control and arming works
            assert await until(pilot, lambda: not banner.has_class("-drift"), 2.0)
            await arm_with_the_pad(pilot, rig)

    run(scenario())


def test_the_keyboard_and_the_pad_fly_together(vehicle_link):
    sim, link = vehicle_link
    rig = Rig(link)

    async def scenario():
        async with rig.app.run_test(size=SIZE) as pilot:
            assert await until(pilot, lambda: rig.pad.status().state == "connected")
            rig.stick(ABS_RY=-1.0)  # forward on the pad
            assert await until(pilot, lambda: any(mc.x == 500 for _, mc in rig.manual()), 2.0)
            t0 = time.monotonic()
            for _ in range(8):  # yaw on the keyboard, held
                await pilot.press("d")
                await pilot.pause(0.04)
            assert any(mc.x == 500 and mc.r == 500 for _, mc in rig.manual(t0))  # both at once
            t1 = time.monotonic()
            panel = rig.app.screen.query_one(StickPanel)
            shown = []  # the panel's rows while the key is held (it redraws on its own timer)
            for presses in range(40):  # a held key wins its axis: back, over the stick's forward
                await pilot.press("s")
                await pilot.pause(0.04)
                shown.append((panel.keys[0], panel.sticks[0], panel.sent[0]))
                if presses >= 7 and (-0.5, 0.5, -0.5) in shown:
                    break
            assert any(mc.x == -500 for _, mc in rig.manual(t1))
            # keys, stick and sent side by side: the key's back, the stick's forward, the key sent
            assert (-0.5, 0.5, -0.5) in shown, shown[-3:]
            await pilot.pause(1.0)  # keys released: the stick again
            t2 = time.monotonic()
            await pilot.pause(0.3)
            assert all(mc.x == 500 and mc.r == 0 for _, mc in rig.manual(t2))
            await pilot.press("space")  # all-stop holds the stick's demand until it is let go
            t3 = time.monotonic()
            await pilot.pause(0.3)
            assert all(mc.x == 0 for _, mc in rig.manual(t3 + 0.06))
            rig.stick(ABS_RY=0.0)
            rig.stick(ABS_RY=-1.0)
            assert await until(pilot, lambda: any(mc.x == 500 for _, mc in rig.manual(t3 + 0.3)), 2.0)

    run(scenario())


def test_pad_buttons_select_modes_and_change_the_gain(vehicle_link):
    sim, link = vehicle_link
    rig = Rig(link)

    async def scenario():
        async with rig.app.run_test(size=SIZE) as pilot:
            status = rig.app.screen.query_one(StatusPanel)
            assert await until(pilot, lambda: status.heard and rig.pad.status().state == "connected")
            await arm_with_the_pad(pilot, rig)
            rig.button("BTN_X")  # depth hold
            assert await until(pilot, lambda: status.mode == "ALT_HOLD", 3.0)
            rig.button("BTN_B")  # manual
            assert await until(pilot, lambda: status.mode == "MANUAL", 3.0)
            rig.hat("ABS_HAT0Y", -1)  # D-pad up: gain 0.5 -> 0.6
            assert await until(pilot, lambda: rig.app.pilot.gain == 0.6, 2.0)
            rig.stick(ABS_RY=-1.0)
            assert await until(pilot, lambda: any(mc.x == 600 for _, mc in rig.manual()), 2.0)
            rig.button("BTN_SELECT")  # disarm, confirmed on the keyboard
            assert await until(pilot, lambda: isinstance(rig.app.screen, ConfirmScreen), 2.0)
            await pilot.press("y")
            assert await until(pilot, lambda: not status.armed, 3.0)

    run(scenario())


def test_a_pad_that_is_not_there_yet_is_picked_up_when_plugged_in(vehicle_link):
    sim, link = vehicle_link
    rig = Rig(link, plugged=False)

    async def scenario():
        async with rig.app.run_test(size=SIZE) as pilot:
            panel = rig.app.screen.query_one(StickPanel)
            assert await until(pilot, lambda: panel.pad_state == "searching" and "no such device" in panel.pad_line)
            assert not rig.app.screen.query_one(GamepadBanner).has_class("-lost")  # never had one: no alarm
            rig.replug()
            assert await until(pilot, lambda: panel.pad_state == "connected", 2.0)

    run(scenario())


def test_the_help_lists_the_gamepad_mapping_in_use(vehicle_link):
    from rov_hil.console.screens.help import HelpScreen

    sim, link = vehicle_link
    rig = Rig(link)

    async def scenario():
        async with rig.app.run_test(size=(120, 60)) as pilot:
            await pilot.press("question_mark")
            assert await until(pilot, lambda: isinstance(rig.app.screen, HelpScreen), 2.0)
            await pilot.pause(0.2)
            text = screen_text(rig.app)
            assert "Gamepad (packaged gamepad mapping)" in text
            assert "ABS_RY inverted" in text and "forward: deadzone 0.10, expo 0.30" in text
            assert "Start (BTN_START)" in text and "D-pad up (ABS_HAT0Y-)" in text and "no lateral thruster" in text

    run(scenario())
