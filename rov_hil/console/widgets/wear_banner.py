"""The relay-wear banner: amber, full width, under the link's, while some relay's rate of
operations would use up its rated life before the set number of flight hours."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot


class WearBanner(Widget):
    text: reactive[str] = reactive("")

    def show(self, snap: Snapshot) -> None:
        w = snap.relay_wear
        self.text = "" if w is None or w.warning is None else f"⚠  {w.warning}: fly gentler or stop  ⚠"

    def watch_text(self, text: str) -> None:
        self.set_class(bool(text), "-warn")

    def render(self) -> Text:
        return Text(self.text, justify="center", style="bold")
