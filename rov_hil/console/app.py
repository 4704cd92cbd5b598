"""The pilot console: a thin Textual App over a Link.

build_app() wires the parts with explicit arguments, the way `hil run` and the tests build
it: a VehicleState fed by a LinkPump that runs in a thread worker (all link I/O there, so
rendering never blocks the link), PilotInput for the keys, an optional Recorder. The App
pushes the MainScreen and, on a steady timer, hands it the latest state snapshot.
"""

from __future__ import annotations

import sys
import threading
import time

from textual import work
from textual.app import App
from textual.binding import Binding

from rov_hil.console.piloting import DEFAULT_GAIN, NEUTRAL, PilotInput
from rov_hil.console.pump import CONTROL_HZ, LinkPump
from rov_hil.console.screens.main import MainScreen
from rov_hil.console.state import VehicleState
from rov_hil.link.records import Link
from rov_hil.telemetry import MAV_SEVERITY_INFO

UI_HZ = 12.0  # redraw rate (>= 10 Hz reads as live to a pilot)


class ConsoleApp(App):
    """Owns the link worker and the redraw timer; the screens do the rest."""

    CSS_PATH = "console.tcss"
    TITLE = "AMC ROV-IV"
    BINDINGS = [Binding("ctrl+q", "quit", "quit", priority=True)]  # noqa: RUF012 (Textual reads it)

    def __init__(self, *, pump: LinkPump, state: VehicleState, pilot: PilotInput | None,
                 nominal_supply_V: float = 12.0, ui_hz: float = UI_HZ, read_only: bool = False,
                 start_link: bool = True, gamepad=None, gamepad_note: str = "") -> None:
        super().__init__()
        self.pump = pump
        self.state = state
        self.pilot = pilot
        self.gamepad = gamepad  # rov_hil.console.gamepad.Gamepad, or None
        self.gamepad_note = gamepad_note
        self.ui_hz = ui_hz
        self.read_only = read_only
        self.start_link = start_link
        self.nominal_supply_V = nominal_supply_V
        self.stop_event = threading.Event()
        self.redraws = 0  # snapshots pushed into the panels
        self.ticks = 0
        self._last_seq = -1
        self._main: MainScreen | None = None
        self.exit_after_s: float | None = None  # hil run --duration

    def get_default_screen(self) -> MainScreen:
        self._main = MainScreen(pilot=self.pilot, submit=self.pump.submit, nominal_supply_V=self.nominal_supply_V,
                                read_only=self.read_only, gamepad=self.gamepad, gamepad_note=self.gamepad_note)
        return self._main

    def on_mount(self) -> None:
        if self.start_link:
            self.link_worker()
        if self.gamepad is not None:
            self.gamepad.start()
        if self.gamepad_note:
            self.state.log_event(MAV_SEVERITY_INFO, self.gamepad_note)
        self.set_interval(1.0 / self.ui_hz, self.redraw)
        if self.exit_after_s:
            self.set_timer(self.exit_after_s, self.action_quit)

    @work(thread=True, exclusive=True, group="link", exit_on_error=True)
    def link_worker(self) -> None:
        """The link loop, off the UI thread."""
        self.pump.run(self.stop_event)
        if self.pilot is not None:  # leave the vehicle with a neutral demand
            self.pump.send_now(NEUTRAL)

    def redraw(self) -> None:
        self.ticks += 1
        if self._main is not None:
            self._main.show_pilot_input()  # the sticks move without new telemetry
        snap = self.state.snapshot()
        if snap.seq == self._last_seq or self._main is None:
            return
        self._last_seq = snap.seq
        self._main.show(snap)
        self.redraws += 1

    async def action_quit(self) -> None:
        self.stop_event.set()
        await super().action_quit()

    def on_unmount(self) -> None:
        self.stop_event.set()
        if self.gamepad is not None:
            self.gamepad.stop()


def build_app(link: Link, *, recorder=None, vehicle=None, pilot: PilotInput | None = None,
              read_only: bool = False, ui_hz: float = UI_HZ, control_hz: float = CONTROL_HZ,
              heartbeat_hz: float | str | None = "auto", gain: float = DEFAULT_GAIN, state: VehicleState | None = None,
              start_link: bool = True, gamepad=None, gamepad_note: str = "") -> ConsoleApp:
    """The console over `link`.

    recorder: a rov_hil.recording.Recorder fed from the link loop (None: no .rrd).
    vehicle: a rov_hil.model Vehicle, for the nominal supply voltage shown (None: 12 V).
    read_only: show, never send (a replay): no piloting, no commands, no GCS heartbeat.
    heartbeat_hz: the GCS HEARTBEAT the vehicle's GCS failsafe watches; "auto": 1 Hz unless the
        link sends its own (VehicleLink does, every heartbeat_period_s); None: never.
    gamepad: a rov_hil.console.gamepad.Gamepad (not started: the app starts and stops it), flown
        beside the keyboard (rov_hil.console.gamepad.pilot.PadPilot); gamepad_note: one line for
        the message log and the sticks panel (why there is none, which pad).
    """
    if heartbeat_hz == "auto":
        heartbeat_hz = None if getattr(link, "heartbeat_period_s", None) else 1.0
    # The relay-wear warning uses the vehicle file's budget (rated operations, target life).
    state = state or VehicleState(relay_budget=vehicle.relay_budget if vehicle is not None else None)
    if read_only:
        pilot = None
        gamepad = None
    elif pilot is None:
        if gamepad is not None:
            from rov_hil.console.gamepad.pilot import PadPilot

            pilot = PadPilot(gamepad, gain=gain)
        else:
            pilot = PilotInput(gain=gain)
    pump = LinkPump(link, state, pilot=pilot, recorder=recorder, control_hz=control_hz,
                    heartbeat_hz=None if read_only else heartbeat_hz)
    supply = float(getattr(vehicle, "supply_V", 12.0)) if vehicle is not None else 12.0
    return ConsoleApp(pump=pump, state=state, pilot=pilot, nominal_supply_V=supply, ui_hz=ui_hz,
                      read_only=read_only, start_link=start_link, gamepad=gamepad, gamepad_note=gamepad_note)


def run_console(link: Link, *, vehicle=None, recorder=None, gamepad=None, duration_s: float | None = None) -> int:
    """`hil run` with a terminal: the console over an open, connected link until the pilot
    quits (or duration_s passes). recorder: the run's rov_hil.recording.Recorder, fed from the
    link loop; gamepad: the run's rov_hil.console.gamepad.options.GamepadChoice (None: no
    gamepad). The caller owns the link and the recorder and closes them. Returns the exit code."""
    from rov_hil.console.gamepad.options import gamepad_service

    note = ""
    pad = None
    if gamepad is not None:
        print(f"hil run: {gamepad.note}", file=sys.stderr, flush=True)
        pad, note = gamepad_service(gamepad), gamepad.note
    app = build_app(link, recorder=recorder, vehicle=vehicle, gamepad=pad, gamepad_note=note)
    if duration_s:
        app.exit_after_s = float(duration_s)
    try:
        app.run()
    finally:
        app.stop_event.set()
        deadline = time.monotonic() + 2.0
        while app.workers and any(not w.is_finished for w in app.workers) and time.monotonic() < deadline:
            time.sleep(0.02)
    return int(app.return_code or 0)
