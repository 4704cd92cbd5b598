"""Depth: the number, its rate (down positive), the hold target, and a vertical gauge."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot


class DepthGauge(Widget):
    depth_m: reactive[float | None] = reactive(None)
    rate_m_s: reactive[float | None] = reactive(None)
    target_m: reactive[float | None] = reactive(None)

    def show(self, snap: Snapshot) -> None:
        self.depth_m = None if snap.depth_m is None else round(snap.depth_m, 2)
        self.rate_m_s = None if snap.depth_rate_m_s is None else round(snap.depth_rate_m_s, 2)
        self.target_m = None if snap.depth_target_m is None else round(snap.depth_target_m, 2)

    def render(self) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        d, rate, tgt = self.depth_m, self.rate_m_s, self.target_m
        if d is None:
            out.append("no SCALED_PRESSURE2 yet", style="dim")
            return out
        out.append(f"{d:6.2f} m", style="bold")
        if rate is not None:
            arrow = "↓" if rate > 0.02 else "↑" if rate < -0.02 else "·"
            out.append(f"  {arrow} {rate:+.2f} m/s")
        out.append("\n")
        out.append("target " + ("—" if tgt is None else f"{tgt:.2f} m"), style="cyan" if tgt is not None else "dim")
        out.append("\n")
        rows = max(self.size.height - 2, 1)
        span = max(2.0, (max(d, tgt or 0.0) * 1.25))
        cur_row = min(rows - 1, max(0, int(round(d / span * (rows - 1)))))
        tgt_row = None if tgt is None else min(rows - 1, max(0, int(round(tgt / span * (rows - 1)))))
        for row in range(rows):
            depth_here = span * row / max(rows - 1, 1)
            label = f"{depth_here:4.1f} " if row % 2 == 0 or rows < 6 else "     "
            out.append(label, style="dim")
            if row == cur_row:
                out.append("█▶", style="bold yellow")
            elif row < cur_row:
                out.append("█ ", style="#1d4e89")
            else:
                out.append("│ ", style="dim")
            if tgt_row == row:
                out.append(" ◀ target", style="cyan")
            if row < rows - 1:
                out.append("\n")
        return out
