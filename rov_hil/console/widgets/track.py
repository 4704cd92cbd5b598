"""A small top-down track (north up) from LOCAL_POSITION_NED, scaled to fit, with the
vehicle's heading as an arrow."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot

ARROWS = "↑↗→↘↓↙←↖"  # by heading, N first
MIN_SPAN_M = 2.0


class TrackPlot(Widget):
    points: reactive[tuple[tuple[float, float], ...]] = reactive(())  # (north, east), rounded
    heading_deg: reactive[float] = reactive(0.0)
    have_position: reactive[bool] = reactive(False)
    guidance: reactive[str] = reactive("")  # active waypoint and cross-track error

    def show(self, snap: Snapshot) -> None:
        parts = []
        if snap.mission_seq is not None:
            parts.append(f"WP {snap.mission_seq + 1}/{snap.mission_total or '?'}")
        if snap.xtrack_m is not None:
            parts.append(f"xtrack {snap.xtrack_m:+.2f} m")
        if snap.wp_dist_m is not None:
            parts.append(f"to go {snap.wp_dist_m:.0f} m")
        self.guidance = "  ".join(parts)
        self.have_position = snap.position_ned_m is not None
        if snap.position_ned_m is not None:
            n, e, _ = snap.position_ned_m
            pts = snap.track_ne[-300:] + ((n, e),)
            self.points = tuple((round(a, 2), round(b, 2)) for a, b in pts)
        self.heading_deg = round(snap.heading_deg or 0.0, -1)

    def render(self) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        if not self.have_position or not self.points:
            out.append("no external positioning:\nno track", style="dim")
            return out
        w = max(self.size.width, 8)
        h = max(self.size.height - (2 if self.guidance else 1), 3)
        ns = [p[0] for p in self.points]
        es = [p[1] for p in self.points]
        cn, ce = (max(ns) + min(ns)) / 2, (max(es) + min(es)) / 2
        # metres per cell, fitting both ranges: a cell is about twice as tall as it is wide
        m_per_row = max((max(ns) - min(ns)) * 1.2 / (h - 1), (max(es) - min(es)) * 1.2 / (w - 1) * 2.0,
                        MIN_SPAN_M / (h - 1))
        m_per_col = m_per_row / 2.0
        grid = [[" "] * w for _ in range(h)]
        for n, e in self.points:
            row = int(round((h - 1) / 2 - (n - cn) / m_per_row))
            col = int(round((w - 1) / 2 + (e - ce) / m_per_col))
            if 0 <= row < h and 0 <= col < w:
                grid[row][col] = "·"
        n, e = self.points[-1]
        row = int(round((h - 1) / 2 - (n - cn) / m_per_row))
        col = int(round((w - 1) / 2 + (e - ce) / m_per_col))
        arrow = ARROWS[int(round(self.heading_deg / 45.0)) % 8]
        for r, line in enumerate(grid):
            if r == row and 0 <= col < w:
                out.append("".join(line[:col]), style="cyan")
                out.append(arrow, style="bold yellow")
                out.append("".join(line[col + 1:]) + "\n", style="cyan")
            else:
                out.append("".join(line) + "\n", style="cyan")
        out.append(f"N↑ {m_per_row:.2f} m/row", style="dim")
        if self.guidance:
            out.append("\n" + self.guidance, style="bold cyan")
        return out
