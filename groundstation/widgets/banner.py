"""The link-loss banner: full width, red, at the top; shown while the link is lost."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from groundstation.state import Snapshot


class LinkBanner(Widget):
    lost: reactive[bool] = reactive(True)
    reason: reactive[str] = reactive("")

    def show(self, snap: Snapshot) -> None:
        h = snap.health
        if h is None:
            reason = "waiting for the link"
        elif not h.connected:
            reason = "link disconnected"
        elif h.heartbeat_age_s is None:
            reason = "no vehicle heartbeat heard yet"
        else:
            reason = f"no vehicle heartbeat for {h.heartbeat_age_s:.0f} s"
        self.lost = snap.link_lost
        self.reason = reason

    def watch_lost(self, lost: bool) -> None:
        self.set_class(lost, "-lost")

    def render(self) -> Text:
        return Text(f"⚠  LINK LOST — {self.reason}  ⚠", justify="center", style="bold")
