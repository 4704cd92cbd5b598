"""The link-loss banner: full width, red, at the top; shown while the link is lost. A replay
that has played to its end says so instead (the recording is over, nothing is lost)."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot


class LinkBanner(Widget):
    lost: reactive[bool] = reactive(True)
    ended: reactive[bool] = reactive(False)
    reason: reactive[str] = reactive("")

    def show(self, snap: Snapshot) -> None:
        h = snap.health
        self.ended = bool(h is not None and h.ended)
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

    def watch_ended(self, ended: bool) -> None:
        self.set_class(ended, "-ended")

    def render(self) -> Text:
        if self.ended:
            return Text("REPLAY FINISHED — the whole flight has been played (Ctrl+Q to quit)", justify="center",
                        style="bold")
        return Text(f"⚠  LINK LOST — {self.reason}  ⚠", justify="center", style="bold")
