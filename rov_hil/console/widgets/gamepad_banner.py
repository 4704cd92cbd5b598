"""The gamepad banner: shown while the pad is lost (red, as the link-loss banner) or while a
stick does not centre (amber: its demand is ignored and arming is refused)."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget


class GamepadBanner(Widget):
    state: reactive[str] = reactive("")  # "" (hidden) | "lost" | "drift"
    text: reactive[str] = reactive("")

    def show(self, status) -> None:
        """status: a GamepadStatus, or None (no gamepad in use)."""
        if status is not None and status.state == "lost":
            self.state = "lost"
            why = status.detail.split(":")[0] or "gone"
            self.text = (f"⚠  GAMEPAD LOST — {status.name} ({why}). Neutral sent: "
                         "plug it back in or fly from the keyboard  ⚠")
        elif status is not None and status.drift:
            self.state = "drift"
            self.text = f"⚠  GAMEPAD STICK NOT CENTRED — {status.off_centre}: sticks ignored, arming refused  ⚠"
        else:
            self.state, self.text = "", ""

    def watch_state(self, state: str) -> None:
        self.set_class(state == "lost", "-lost")
        self.set_class(state == "drift", "-drift")

    def render(self) -> Text:
        return Text(self.text, justify="center", style="bold")
