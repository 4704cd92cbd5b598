"""Velocities: forward/starboard speed in the body's heading, NED velocity, vertical speed."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot


class VelocityPanel(Widget):
    body_m_s: reactive[tuple[float, float] | None] = reactive(None)
    ned_m_s: reactive[tuple[float, float, float] | None] = reactive(None)
    position_m: reactive[tuple[float, float, float] | None] = reactive(None)
    vertical_m_s: reactive[float | None] = reactive(None)  # from depth rate (down positive)

    def show(self, snap: Snapshot) -> None:
        b = snap.body_velocity_m_s
        self.body_m_s = None if b is None else (round(b[0], 2), round(b[1], 2))
        v = snap.velocity_ned_m_s
        self.ned_m_s = None if v is None else tuple(round(c, 2) for c in v)
        p = snap.position_ned_m
        self.position_m = None if p is None else tuple(round(c, 1) for c in p)
        self.vertical_m_s = None if snap.depth_rate_m_s is None else round(snap.depth_rate_m_s, 2)

    def render(self) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        if self.body_m_s is None or self.ned_m_s is None:
            out.append("no external positioning\n(LOCAL_POSITION_NED)\n", style="dim")
            if self.vertical_m_s is not None:
                out.append(f"down  {self.vertical_m_s:+6.2f} m/s  (depth rate)")
            return out
        u, v = self.body_m_s
        vn, ve, vd = self.ned_m_s
        out.append(f"fwd   {u:+6.2f} m/s\n", style="bold")
        out.append(f"stbd  {v:+6.2f} m/s\n")
        out.append(f"down  {vd:+6.2f} m/s\n")
        out.append(f"N {vn:+5.2f}  E {ve:+5.2f} m/s\n", style="dim")
        if self.position_m is not None:
            n, e, d = self.position_m
            out.append(f"pos N {n:+.1f} E {e:+.1f} D {d:+.1f} m", style="dim")
        return out
