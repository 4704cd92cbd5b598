"""The flight screen: every panel, the link-loss banner, keyboard piloting."""

from __future__ import annotations

from typing import Callable

from textual import events
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid
from textual.screen import Screen
from textual.widgets import Footer

from hil.telemetry import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MODES,
    CommandLong,
    Record,
)

from groundstation.piloting import PilotInput
from groundstation.screens.confirm import ConfirmScreen
from groundstation.screens.help import HelpScreen
from groundstation.screens.keys import MODE_KEYS
from groundstation.state import Snapshot
from groundstation.widgets import (
    AttitudeIndicator,
    BatteryPanel,
    DepthGauge,
    HeadingTape,
    LinkBanner,
    LinkHealthPanel,
    MessageLog,
    StatusPanel,
    ThrusterPanel,
    TrackPlot,
    VelocityPanel,
)


def arm_command(arm: bool) -> CommandLong:
    return CommandLong(MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if arm else 0.0, 0, 0, 0, 0, 0, 0))


def mode_command(name: str) -> CommandLong:
    """ArduSub's DO_SET_MODE: param1 = custom-mode flag, param2 = the custom mode number."""
    return CommandLong(MAV_CMD_DO_SET_MODE, (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(MODES[name]), 0, 0, 0, 0, 0))


class MainScreen(Screen):
    BINDINGS = [
        Binding("space", "all_stop", "ALL-STOP"),
        Binding("A", "arm_toggle", "arm/disarm"),
        Binding("plus_sign,equals_sign", "gain(1)", "gain+"),
        Binding("minus,hyphen_minus", "gain(-1)", "gain-"),
        Binding("question_mark,f1", "help", "help"),
    ] + [Binding(k, f"mode('{m}')", m, show=False) for k, m in MODE_KEYS.items()]

    def __init__(self, *, pilot: PilotInput | None, submit: Callable[[Record], None],
                 nominal_supply_V: float = 12.0, read_only: bool = False) -> None:
        super().__init__()
        self.pilot = pilot
        self.submit = submit
        self.read_only = read_only or pilot is None
        self.nominal_supply_V = nominal_supply_V
        self.armed = False
        self.last_snapshot: Snapshot | None = None

    def compose(self) -> ComposeResult:
        yield LinkBanner(id="banner")
        with Grid(id="panels"):
            yield StatusPanel(id="status", classes="panel")
            yield BatteryPanel(id="battery", classes="panel", nominal_V=self.nominal_supply_V)
            yield LinkHealthPanel(id="link-health", classes="panel")
            yield AttitudeIndicator(id="attitude", classes="panel")
            yield HeadingTape(id="heading", classes="panel")
            yield DepthGauge(id="depth", classes="panel")
            yield VelocityPanel(id="velocities", classes="panel")
            yield ThrusterPanel(id="thrusters", classes="panel")
            yield TrackPlot(id="track", classes="panel")
            yield MessageLog(id="messages", classes="panel")
        yield Footer()

    def on_mount(self) -> None:
        titles = {"status": "vehicle", "battery": "supply", "link-health": "link", "attitude": "attitude",
                  "heading": "heading", "depth": "depth", "velocities": "velocities", "thrusters": "thrusters",
                  "track": "track (top-down)", "messages": "messages"}
        for wid, title in titles.items():
            self.query_one(f"#{wid}").border_title = title
        self.query_one(StatusPanel).read_only = self.read_only
        self._panels = [self.query_one(t) for t in (LinkBanner, StatusPanel, BatteryPanel, LinkHealthPanel,
                                                    AttitudeIndicator, HeadingTape, DepthGauge, VelocityPanel,
                                                    TrackPlot, MessageLog)]
        self._thrusters = self.query_one(ThrusterPanel)

    def show(self, snap: Snapshot) -> None:
        """Push a snapshot into every panel (each repaints only if what it shows changed)."""
        self.last_snapshot = snap
        self.armed = snap.armed
        for panel in self._panels:
            panel.show(snap)
        self._thrusters.show(snap, gain=None if self.pilot is None else self.pilot.gain)

    # -- keys -----------------------------------------------------------------------------

    def on_key(self, event: events.Key) -> None:
        if self.pilot is not None and self.pilot.press(event.key):
            event.stop()
            event.prevent_default()

    def action_all_stop(self) -> None:
        if self.pilot is not None:
            self.pilot.all_stop()
            self.notify("ALL-STOP", severity="warning", timeout=1.5)

    def action_gain(self, step: int) -> None:
        if self.pilot is None:
            return
        g = self.pilot.gain_up() if step > 0 else self.pilot.gain_down()
        self._thrusters.gain = g

    def action_help(self) -> None:
        self.app.push_screen(HelpScreen())

    def action_arm_toggle(self) -> None:
        if self.read_only:
            self.notify("replay: read-only", severity="warning")
            return
        arm = not self.armed
        question = "ARM the thrusters?" if arm else "DISARM the thrusters?"
        detail = ("The relays will switch on the pilot's demand." if arm
                  else "All thrusters stop; the vehicle drifts.")

        def done(confirmed: bool | None) -> None:
            if confirmed:
                self.submit(arm_command(arm))
            else:
                self.notify("arm cancelled" if arm else "disarm cancelled", timeout=1.5)

        self.app.push_screen(ConfirmScreen(question, detail), done)

    def action_mode(self, name: str) -> None:
        if self.read_only:
            self.notify("replay: read-only", severity="warning")
            return
        self.submit(mode_command(name))
