"""The flight screen: every panel, the link-loss banner, keyboard piloting."""

from __future__ import annotations

from collections.abc import Callable

from textual import events
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Vertical
from textual.screen import Screen
from textual.widgets import Footer

from rov_hil.console.piloting import PilotInput
from rov_hil.console.screens.confirm import ConfirmScreen
from rov_hil.console.screens.help import HelpScreen
from rov_hil.console.screens.keys import MODE_KEYS
from rov_hil.console.state import Snapshot
from rov_hil.console.widgets import (
    AttitudeIndicator,
    BatteryPanel,
    DepthGauge,
    GamepadBanner,
    HeadingTape,
    LinkBanner,
    LinkHealthPanel,
    MessageLog,
    StatusPanel,
    StickPanel,
    ThrusterPanel,
    TrackPlot,
    VelocityPanel,
    WearBanner,
)
from rov_hil.telemetry import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_SEVERITY_WARNING,
    MODES,
    CommandLong,
    Record,
)


def arm_command(arm: bool) -> CommandLong:
    return CommandLong(MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if arm else 0.0, 0, 0, 0, 0, 0, 0))


def mode_command(name: str) -> CommandLong:
    """ArduSub's DO_SET_MODE: param1 = custom-mode flag, param2 = the custom mode number."""
    return CommandLong(
        MAV_CMD_DO_SET_MODE, (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(MODES[name]), 0, 0, 0, 0, 0)
    )


class MainScreen(Screen):
    BINDINGS = [
        Binding("space", "all_stop", "ALL-STOP"),
        Binding("A", "arm_toggle", "arm/disarm"),
        Binding("plus_sign,equals_sign", "gain(1)", "gain+"),
        Binding("minus,hyphen_minus", "gain(-1)", "gain-"),
        Binding("question_mark,f1", "help", "help"),
    ] + [Binding(k, f"mode('{m}')", m, show=False) for k, m in MODE_KEYS.items()]

    def __init__(
        self,
        *,
        pilot: PilotInput | None,
        submit: Callable[[Record], None],
        nominal_supply_V: float = 12.0,
        read_only: bool = False,
        gamepad=None,
        gamepad_note: str = "",
    ) -> None:
        super().__init__()
        self.pilot = pilot
        self.gamepad = gamepad  # rov_hil.console.gamepad.Gamepad or None
        self.gamepad_note = gamepad_note
        self._confirming: str | None = None  # "arm" / "disarm" while the confirmation is open
        self.submit = submit
        self.read_only = read_only or pilot is None
        self.nominal_supply_V = nominal_supply_V
        self.armed = False
        self.last_snapshot: Snapshot | None = None

    def compose(self) -> ComposeResult:
        yield LinkBanner(id="banner")
        yield GamepadBanner(id="gamepad-banner")
        yield WearBanner(id="wear-banner")
        with Grid(id="panels"):
            yield StatusPanel(id="status", classes="panel")
            yield BatteryPanel(id="battery", classes="panel", nominal_V=self.nominal_supply_V)
            yield LinkHealthPanel(id="link-health", classes="panel")
            yield AttitudeIndicator(id="attitude", classes="panel")
            yield HeadingTape(id="heading", classes="panel")
            yield DepthGauge(id="depth", classes="panel")
            yield VelocityPanel(id="velocities", classes="panel")
            with Vertical(id="pilot-column"):
                yield ThrusterPanel(id="thrusters", classes="panel")
                yield StickPanel(id="sticks", classes="panel")
            yield TrackPlot(id="track", classes="panel")
            yield MessageLog(id="messages", classes="panel")
        yield Footer()

    def on_mount(self) -> None:
        titles = {
            "status": "vehicle",
            "battery": "supply",
            "link-health": "link",
            "attitude": "attitude",
            "heading": "heading",
            "depth": "depth",
            "velocities": "velocities",
            "thrusters": "thrusters",
            "track": "track (top-down)",
            "messages": "messages",
            "sticks": "pilot input",
        }
        for wid, title in titles.items():
            self.query_one(f"#{wid}").border_title = title
        self.query_one(StatusPanel).read_only = self.read_only
        self._panels = [
            self.query_one(t)
            for t in (
                LinkBanner,
                StatusPanel,
                BatteryPanel,
                LinkHealthPanel,
                AttitudeIndicator,
                HeadingTape,
                DepthGauge,
                VelocityPanel,
                TrackPlot,
                MessageLog,
                WearBanner,
            )
        ]
        self._thrusters = self.query_one(ThrusterPanel)
        self._sticks = self.query_one(StickPanel)
        self._sticks.border_subtitle = "keys · stick · sent"
        self._gamepad_banner = self.query_one(GamepadBanner)
        self.show_pilot_input()

    def show(self, snap: Snapshot) -> None:
        """Push a snapshot into every panel (each repaints only if what it shows changed)."""
        if not hasattr(self, "_panels"):
            return  # the app's timer can fire before this screen's on_mount has run
        self.last_snapshot = snap
        self.armed = snap.armed
        for panel in self._panels:
            panel.show(snap)
        self._thrusters.show(snap, gain=None if self.pilot is None else self.pilot.gain)

    def show_pilot_input(self) -> None:
        """The keys' and the sticks' demands, the pad's state and banner; the pad's buttons and
        events. On the app's redraw timer, telemetry or not."""
        if not hasattr(self, "_sticks"):
            return
        demands = getattr(self.pilot, "demands", None)
        status = self.gamepad.status() if self.gamepad is not None else None
        if demands is not None:
            self._sticks.show(demands(), status)
        elif self.pilot is not None:
            d = self.pilot.demand()
            keys = (d.forward, 0.0, d.vertical, d.yaw)
            self._sticks.show(_KeysOnly(keys), None, self.gamepad_note or "no gamepad")
        else:
            self._sticks.show(None, None, "replay: read-only")
        self._gamepad_banner.show(status)
        if self.gamepad is None:
            return
        for severity, text in self.gamepad.take_events():
            self.app.state.log_event(severity, text)
        for action in self.gamepad.take_actions():
            self.gamepad_action(action)

    def gamepad_action(self, action: str) -> None:
        """A gamepad button's action (rov_hil.console.gamepad.mapping.ACTIONS)."""
        top = self.app.screen
        if isinstance(top, ConfirmScreen):
            # the button that asked confirms; any other cancels
            wanted = {"arm": ("arm", "arm_toggle"), "disarm": ("disarm", "arm_toggle")}.get(self._confirming or "", ())
            top.dismiss(action in wanted)
            return
        if action == "arm":
            if self.armed:
                self.notify("already armed", timeout=1.5)
            else:
                self.request_arm(True)
        elif action == "disarm":
            if not self.armed:
                self.notify("already disarmed", timeout=1.5)
            else:
                self.request_arm(False)
        elif action == "arm_toggle":
            self.request_arm(not self.armed)
        elif action == "all_stop":
            self.action_all_stop()
        elif action in ("gain_up", "gain_down"):
            self.action_gain(1 if action == "gain_up" else -1)
        elif action.startswith("mode "):
            self.action_mode(action.split(None, 1)[1])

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
        from rov_hil.console.screens.keys import gamepad_help

        self.app.push_screen(HelpScreen(gamepad_help(self.gamepad.mapping) if self.gamepad is not None else None))

    def action_arm_toggle(self) -> None:
        self.request_arm(not self.armed)

    def request_arm(self, arm: bool) -> None:
        """Ask the pilot to confirm arming (True) or disarming; arming is refused while a
        gamepad stick does not centre."""
        if self.read_only:
            self.notify("replay: read-only", severity="warning")
            return
        status = self.gamepad.status() if arm and self.gamepad is not None else None
        if status is not None and status.drift:
            why = f"arming refused: gamepad stick not centred: {status.off_centre}"
            self.app.state.log_event(MAV_SEVERITY_WARNING, why)
            self.notify(why, severity="error", timeout=4)
            return
        question = "ARM the thrusters?" if arm else "DISARM the thrusters?"
        detail = "The relays will switch on the pilot's demand." if arm else "All thrusters stop; the vehicle drifts."

        if self.gamepad is not None:
            from rov_hil.console.gamepad.mapping import pad_label

            button = " / ".join(
                pad_label(c)
                for c in self.gamepad.mapping.controls_for("arm" if arm else "disarm")
                + self.gamepad.mapping.controls_for("arm_toggle")
            )
            if button:
                detail += f"\nOn the gamepad: {button} again confirms."

        def done(confirmed: bool | None) -> None:
            self._confirming = None
            if confirmed:
                self.submit(arm_command(arm))
            else:
                self.notify("arm cancelled" if arm else "disarm cancelled", timeout=1.5)

        self._confirming = "arm" if arm else "disarm"
        self.app.push_screen(ConfirmScreen(question, detail), done)

    def action_mode(self, name: str) -> None:
        if self.read_only:
            self.notify("replay: read-only", severity="warning")
            return
        self.submit(mode_command(name))


class _KeysOnly:
    """The keyboard's demand in the sticks panel's shape, when no gamepad is in use."""

    def __init__(self, keys: tuple[float, float, float, float]) -> None:
        self.keys = keys
        self.sticks = (0.0, 0.0, 0.0, 0.0)
        self.sent = keys
