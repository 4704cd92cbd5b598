"""Roll and pitch: an artificial horizon drawn in character cells, with the numbers."""

from __future__ import annotations

import math

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot

DEG_PER_ROW = 5.0  # pitch scale of the horizon
SKY = "on #1d4e89"
WATER = "on #0b2239"


class AttitudeIndicator(Widget):
    """Horizon tilted by roll and shifted by pitch; the vehicle symbol stays in the middle."""

    roll_deg: reactive[float] = reactive(0.0)
    pitch_deg: reactive[float] = reactive(0.0)
    valid: reactive[bool] = reactive(False)

    def show(self, snap: Snapshot) -> None:
        self.valid = snap.have_attitude
        self.roll_deg = round(math.degrees(snap.roll_rad), 1)
        self.pitch_deg = round(math.degrees(snap.pitch_rad), 1)

    def render(self) -> Text:
        w = max(self.size.width, 11)
        h = max(self.size.height - 1, 3)
        out = Text(no_wrap=True, overflow="crop")
        if not self.valid:
            out.append("no ATTITUDE yet\n" + "\n" * (h - 1), style="dim")
        else:
            cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
            slope = math.tan(math.radians(max(-80.0, min(80.0, self.roll_deg)))) / 2.0  # cells are 2:1
            shift = self.pitch_deg / DEG_PER_ROW  # nose up: the horizon moves down
            mid_row, mid_col = int(round(cy)), int(cx)
            for row in range(h):
                # one run per cell kind: few spans per row keep the repaint cheap
                runs: list[list] = []
                for col in range(w):
                    # horizon row at this column (screen y grows down; roll right lifts the right side)
                    below = row - (cy + shift - slope * (col - cx))
                    style = WATER if below > 0.5 else SKY
                    ch = "─" if abs(below) <= 0.5 else " "
                    if row == mid_row and abs(col - cx) <= 3:
                        ch = "◆" if col == mid_col else "━"
                        style = style + " bold yellow"
                    if runs and runs[-1][1] == style:
                        runs[-1][0].append(ch)
                    else:
                        runs.append([[ch], style])
                for chars, style in runs:
                    out.append("".join(chars), style=style)
                out.append("\n")
        out.append(f"roll {self.roll_deg:+5.1f}°  pitch {self.pitch_deg:+5.1f}°")
        return out
