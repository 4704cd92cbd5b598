"""Heading: a compass tape with the heading under the lubber line, and the yaw rate."""

from __future__ import annotations

import math

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot

DEG_PER_CELL = 5
CARDINALS = {0: "N", 45: "NE", 90: "E", 135: "SE", 180: "S", 225: "SW", 270: "W", 315: "NW"}


class HeadingTape(Widget):
    heading_deg: reactive[int | None] = reactive(None)
    yaw_rate_deg_s: reactive[float] = reactive(0.0)

    def show(self, snap: Snapshot) -> None:
        self.heading_deg = None if snap.heading_deg is None else int(round(snap.heading_deg)) % 360
        self.yaw_rate_deg_s = round(math.degrees(snap.rates_rad_s[2]), 1)

    def render(self) -> Text:
        w = max(self.size.width, 11)
        out = Text(no_wrap=True, overflow="crop")
        hdg = self.heading_deg
        if hdg is None:
            out.append("no heading yet", style="dim")
            return out
        half = w // 2
        marks, ticks = [" "] * w, [" "] * w
        for col in range(w):
            deg = (hdg + (col - half) * DEG_PER_CELL) % 360
            # the mark whose 5-degree cell this column covers
            base = int(round(deg / DEG_PER_CELL)) * DEG_PER_CELL % 360
            if base % 45 == 0:
                ticks[col] = "┃"
            elif base % 15 == 0:
                ticks[col] = "╵"
        for col in range(w):
            deg = (hdg + (col - half) * DEG_PER_CELL) % 360
            base = int(round(deg / DEG_PER_CELL)) * DEG_PER_CELL % 360
            if base in CARDINALS:
                label = CARDINALS[base]
                start = col - len(label) // 2
                for i, ch in enumerate(label):
                    if 0 <= start + i < w:
                        marks[start + i] = ch
        out.append(" " * half + "▼\n", style="bold yellow")
        out.append("".join(marks) + "\n", style="bold")
        out.append("".join(ticks) + "\n", style="cyan")
        out.append(f"HDG {hdg:03d}°", style="bold")
        out.append(f"  r {self.yaw_rate_deg_s:+5.1f}°/s")
        return out
