"""The stick demands beside the keyboard's: what each input asks for and what goes out.

One row per demand (forward, lateral, vertical, yaw), after the pilot gain: the keyboard's,
the gamepad's, and the one sent (a held key wins its axis); the columns are named in the
panel's bottom border. Above them the pad's state: its name, searching and why, lost, or a
stick that does not centre. Lateral is marked n/a when it is asked for: the AMC ROV-IV has no
lateral thruster.
"""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

ROWS = (("fwd", 0), ("lat", 1), ("up", 2), ("yaw", 3))


class StickPanel(Widget):
    keys: reactive[tuple[float, float, float, float]] = reactive((0.0, 0.0, 0.0, 0.0))
    sticks: reactive[tuple[float, float, float, float]] = reactive((0.0, 0.0, 0.0, 0.0))
    sent: reactive[tuple[float, float, float, float]] = reactive((0.0, 0.0, 0.0, 0.0))
    pad_state: reactive[str] = reactive("off")  # off | searching | connected | drift | lost
    pad_line: reactive[str] = reactive("")

    def show(self, demands=None, status=None, note: str = "") -> None:
        """demands: rov_hil.console.gamepad.pilot.Demands; status: GamepadStatus (None: no pad)."""
        if demands is not None:
            self.keys = _r(demands.keys)
            self.sticks = _r(demands.sticks)
            self.sent = _r(demands.sent)
        if status is None:
            self.pad_state, self.pad_line = "off", note or "no gamepad"
        elif status.state == "connected":
            if status.drift:
                self.pad_state, self.pad_line = "drift", f"NOT CENTRED: {status.off_centre}"
            elif status.centre_required:
                self.pad_state, self.pad_line = "drift", "let go of the sticks (all-stop)"
            else:
                self.pad_state, self.pad_line = "connected", status.name or "gamepad"
        elif status.state == "lost":
            self.pad_state, self.pad_line = "lost", f"LOST: {status.name}"
        else:
            self.pad_state, self.pad_line = "searching", status.detail or "looking for a gamepad"
        self.set_class(self.pad_state in ("lost", "drift"), "-alert")

    def render(self) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        style = {"connected": "bold green", "drift": "bold black on yellow", "lost": "bold white on red",
                 "searching": "dim", "off": "dim"}[self.pad_state]
        out.append(self.pad_line, style=style)
        for label, i in ROWS:
            k, s, v = self.keys[i], self.sticks[i], self.sent[i]
            out.append(f"\n{label:<4}")
            out.append(f"{k:+6.2f}" if k else "     —", style="yellow" if k else "dim")
            out.append(f"{s:+6.2f}" if s else "     —", style="cyan" if s else "dim")
            out.append(f"{v:+6.2f}", style="yellow" if k else "bold cyan" if v else "dim")
            if label == "lat" and v:
                out.append(" n/a", style="dim italic")
        return out


def _r(v) -> tuple[float, float, float, float]:
    return tuple(round(float(x), 2) + 0.0 for x in v)  # type: ignore[return-value]
