"""The console against the emulated firmware over a real pty (rov_hil.link.pty_pair.SimVehicle).

Each test builds the app the way `hil run` does (build_app over a VehicleLink), drives it
with Textual's Pilot, and checks what the panels show and what went over the wire.
"""

from __future__ import annotations

import asyncio
import os
import signal
import time

import pytest

from rov_hil.console.app import build_app
from rov_hil.console.widgets import (
    AttitudeIndicator,
    BatteryPanel,
    DepthGauge,
    HeadingTape,
    LinkBanner,
    LinkHealthPanel,
    MessageLog,
    StatusPanel,
    ThrusterPanel,
)
from rov_hil.link.pty_pair import SimVehicle
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.model.vehicle import load_vehicle
from rov_hil.telemetry import ManualControl, ScaledPressure2, ServoOutputRaw, SysStatus

SIZE = (120, 36)


class Spy:
    """Wraps a real VehicleLink's send() to keep what the console sent, with the time."""

    def __init__(self, link: VehicleLink) -> None:
        self.sent: list[tuple[float, object]] = []
        self.servo: list[tuple[float, tuple]] = []
        self._send, self._poll = link.send, link.poll
        link.send = self.send
        link.poll = self.poll

    def send(self, record) -> None:
        self.sent.append((time.monotonic(), record))
        self._send(record)

    def poll(self, timeout_s: float = 0.05):
        frames = self._poll(timeout_s)
        now = time.monotonic()
        for f in frames:
            if isinstance(f.record, ServoOutputRaw):
                self.servo.append((now, f.record.levels))
        return frames

    def manual(self, since: float = 0.0) -> list[tuple[float, ManualControl]]:
        return [(t, r) for t, r in self.sent if isinstance(r, ManualControl) and t >= since]


@pytest.fixture
def vehicle_link(tmp_path):
    with SimVehicle(speed=1.0) as sim:
        link = VehicleLink.open(sim.path, sim.baud, tlog=tmp_path / "flight.tlog")
        try:
            yield sim, link
        finally:
            link.close()


def screen_text(app) -> str:
    strips = app.screen._compositor.render_strips()
    return "\n".join("".join(seg.text for seg in strip) for strip in strips)


async def until(pilot, condition, timeout_s: float = 6.0, step_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        await pilot.pause(step_s)
    return condition()


async def hold(pilot, key: str, seconds: float, repeat_s: float = 0.04) -> list[tuple[float, float]]:
    """A held key as a terminal reports it: a press, then auto-repeats. Returns, per press,
    the interval in which the app handled it (the press call's start and return)."""
    end = time.monotonic() + seconds
    presses = []
    while time.monotonic() < end:
        start = time.monotonic()
        await pilot.press(key)
        presses.append((start, time.monotonic()))
        await pilot.pause(repeat_s)
    return presses


def held_at(t: float, presses: list[tuple[float, float]]) -> bool | None:
    """Must a demand be up (True) or down (False) at t, given when the presses were handled
    (a press holds >= 0.3 s and <= 0.7 s)? None when timing alone cannot say."""
    if any(e <= t <= s + 0.3 for s, e in presses):
        return True
    if all(t > e + 0.7 for s, e in presses if s <= t):
        return False
    return None


def run(coro) -> None:
    asyncio.run(coro)


def test_telemetry_reaches_the_panels(vehicle_link):
    sim, link = vehicle_link
    app = build_app(link, vehicle=load_vehicle())

    async def scenario():
        async with app.run_test(size=SIZE) as pilot:
            status = app.screen.query_one(StatusPanel)
            depth = app.screen.query_one(DepthGauge)
            assert await until(pilot, lambda: status.heard and depth.depth_m is not None
                               and app.screen.query_one(BatteryPanel).voltage_V is not None)
            await pilot.pause(0.3)
            truth = link.latest(ScaledPressure2)
            assert depth.depth_m == pytest.approx(truth.depth_m, abs=0.05)
            assert status.mode == "MANUAL" and not status.armed
            assert app.screen.query_one(AttitudeIndicator).valid
            assert app.screen.query_one(HeadingTape).heading_deg is not None
            assert app.screen.query_one(ThrusterPanel).servo_us == (1500, 1500, 1500)
            assert app.screen.query_one(BatteryPanel).voltage_V == pytest.approx(
                link.latest(SysStatus).voltage_V, abs=0.1)
            health = app.screen.query_one(LinkHealthPanel).health
            assert health is not None and health[0] is True  # connected
            assert not app.screen.query_one(LinkBanner).has_class("-lost")
            text = screen_text(app)
            assert "DISARMED  MANUAL" in text and "LINK LOST" not in text
            # the panels redraw on a steady timer while telemetry streams in (the bench measures the rate)
            before = app.redraws
            await pilot.pause(1.0)
            assert app.redraws - before >= 8

    run(scenario())


def test_keys_produce_the_right_manual_control(vehicle_link):
    sim, link = vehicle_link
    spy = Spy(link)
    app = build_app(link)

    async def scenario():
        async with app.run_test(size=SIZE) as pilot:
            status = app.screen.query_one(StatusPanel)
            assert await until(pilot, lambda: status.heard)
            await pilot.press("A")
            await pilot.press("y")
            assert await until(pilot, lambda: status.armed, 3.0)

            # MANUAL_CONTROL streams at >= 10 Hz, neutral while no key is held
            t0 = time.monotonic()
            await pilot.pause(1.0)
            idle = spy.manual(t0)
            assert len(idle) >= 10
            assert all((m.x, m.y, m.z, m.r) == (0, 0, 500, 0) for _, m in idle)

            # forward, held: x = 1000 * gain (0.5) while held, both main relays forward
            t_hold = time.monotonic()
            presses = await hold(pilot, "w", 1.0)
            t_release = time.monotonic()
            during = [(t, m) for t, m in spy.manual(t_hold) if t <= t_release + 1.5]
            for t, m in during:  # each demand sent agrees with the keys pressed before it
                assert m.z == 500 and m.r == 0 and m.x in (0, 500)
                want = held_at(t, presses)
                if want is not None:
                    assert (m.x == 500) == want, (t - t_hold, m.x, [(a - t_hold, b - t_hold) for a, b in presses])
            assert sum(m.x == 500 for _, m in during) >= 5  # the demand went out while the key was held
            # released: neutral within the hold (0.3 s after a repeat, 0.7 s at most) and a control period
            await pilot.pause(1.2)
            after = spy.manual(presses[-1][1] + 0.8)
            assert len(after) >= 5 and all(m.x == 0 for _, m in after), [m.x for _, m in spy.manual(t_release)]
            # both main relays went forward while it was held (the firmware acted on it)
            assert any(lv[:2] == (1, 1) for t, lv in spy.servo if t_hold < t <= t_release + 0.8)

            # gain up, then yaw right and up together
            await pilot.press("plus_sign")
            t_yaw = time.monotonic()
            # held for a second each, then a control period more: on a loaded machine the
            # 10 Hz sender can be late, and only what was sent is asserted
            await hold(pilot, "d", 1.0)
            await hold(pilot, "r", 1.0)
            await pilot.pause(0.3)
            sent = [m for _, m in spy.manual(t_yaw + 0.1)]
            assert any(m.r == 600 for m in sent) and any(m.z == 800 for m in sent), [(m.r, m.z) for m in sent]

            # all-stop clears a held demand at once
            await pilot.press("s")
            await pilot.press("space")
            t_stop = time.monotonic()
            await pilot.pause(0.5)
            stopped = spy.manual(t_stop + 0.15)
            assert stopped and all(m.x == 0 for _, m in stopped), [m.x for _, m in spy.manual(t_stop)]

    run(scenario())


def test_link_loss_banner_appears_and_clears(vehicle_link):
    sim, link = vehicle_link
    app = build_app(link)

    async def scenario():
        async with app.run_test(size=SIZE) as pilot:
            banner = app.screen.query_one(LinkBanner)
            assert await until(pilot, lambda: not banner.has_class("-lost"))
            assert banner.styles.display == "none"
            os.kill(sim.pid, signal.SIGSTOP)  # the vehicle goes silent
            try:
                assert await until(pilot, lambda: banner.has_class("-lost"), 6.0)
                assert banner.styles.display == "block"
                assert "LINK LOST" in screen_text(app)
            finally:
                os.kill(sim.pid, signal.SIGCONT)
            assert await until(pilot, lambda: not banner.has_class("-lost"), 5.0)
            assert "LINK LOST" not in screen_text(app).split("\n")[0]
            log = app.screen.query_one(MessageLog)
            texts = [line.text for line in app.state.snapshot().messages]
            assert any(t.startswith("LINK LOST") for t in texts) and "link regained" in texts
            assert log.shown_seq >= 2

    run(scenario())


def test_arming_needs_confirmation_and_modes_are_selected_by_number(vehicle_link):
    sim, link = vehicle_link
    app = build_app(link)

    async def scenario():
        async with app.run_test(size=SIZE) as pilot:
            status = app.screen.query_one(StatusPanel)
            assert await until(pilot, lambda: status.heard)
            await pilot.press("A")
            assert "ARM the thrusters?" in screen_text(app)
            await pilot.press("n")  # cancel
            await pilot.pause(1.0)
            assert not status.armed
            await pilot.press("A")
            await pilot.press("y")
            assert await until(pilot, lambda: status.armed, 3.0)
            await pilot.press("3")
            assert await until(pilot, lambda: status.mode == "ALT_HOLD", 3.0)
            assert await until(pilot, lambda: app.screen.query_one(DepthGauge).target_m is not None, 2.0)
            await pilot.press("A")
            assert "DISARM the thrusters?" in screen_text(app)
            await pilot.press("y")
            assert await until(pilot, lambda: not status.armed, 3.0)
            texts = [m.text for m in app.state.snapshot().messages]
            assert "vehicle ARMED" in texts and "vehicle DISARMED" in texts and "mode ALT_HOLD" in texts

    run(scenario())


def test_help_screen_lists_every_key():
    from rov_hil.console.piloting import AXIS_KEYS
    from rov_hil.console.screens.help import HelpScreen
    from rov_hil.console.screens.keys import MODE_KEYS

    class Silent:
        def poll(self, timeout_s=0.05):
            time.sleep(timeout_s)
            return []

        def send(self, record):
            pass

        def health(self):
            from rov_hil.link.records import LinkHealth
            return LinkHealth(True, None)

        def close(self):
            pass

    app = build_app(Silent())

    async def scenario():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.press("question_mark")
            await pilot.pause(0.2)
            assert isinstance(app.screen, HelpScreen)
            text = screen_text(app)
            for label in {ak.label for ak in AXIS_KEYS.values()}:
                assert label in text
            for mode in MODE_KEYS.values():
                assert f"mode {mode}" in text
            assert "ALL-STOP" in text and "Shift+A" in text and "Ctrl+Q" in text
            assert "never releases" in text
            await pilot.press("escape")
            await pilot.pause(0.1)
            assert not isinstance(app.screen, HelpScreen)

    run(scenario())
