"""Armed state and mode, the failsafe flag, and the vehicle's clock."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot


class StatusPanel(Widget):
    armed: reactive[bool] = reactive(False)
    mode: reactive[str] = reactive("—")
    failsafe: reactive[bool] = reactive(False)
    heard: reactive[bool] = reactive(False)
    vehicle_time_s: reactive[int | None] = reactive(None)
    read_only: reactive[bool] = reactive(False)

    def show(self, snap: Snapshot) -> None:
        self.heard = snap.heard_vehicle
        self.armed = snap.armed
        self.mode = snap.mode
        self.failsafe = snap.failsafe
        self.vehicle_time_s = None if snap.t_vehicle_s is None else int(snap.t_vehicle_s)
        self.set_class(snap.armed, "-armed")

    def render(self) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        if not self.heard:
            out.append("no vehicle HEARTBEAT yet\n", style="dim")
        elif self.armed:
            out.append(" ARMED ", style="bold white on red")
        else:
            out.append(" DISARMED ", style="bold black on green")
        if self.heard:
            out.append(f" {self.mode}\n", style="bold")
        if self.failsafe:
            out.append(" FAILSAFE ", style="bold white on red")
            out.append(" ")
        t = self.vehicle_time_s
        out.append("vehicle clock " + ("—" if t is None else f"{t // 60:d}:{t % 60:02d}"), style="dim")
        if self.read_only:
            out.append("\nREPLAY (read-only)", style="bold magenta")
        return out
