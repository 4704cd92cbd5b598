"""Battery: the thruster supply voltage (SYS_STATUS) against its nominal value, and current."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot

LOW_FRACTION = 0.85  # below 85 % of nominal: warn (a 12 V lead-acid at ~10.2 V)


class BatteryPanel(Widget):
    voltage_V: reactive[float | None] = reactive(None)
    current_A: reactive[float | None] = reactive(None)

    def __init__(self, *, nominal_V: float = 12.0, **kwargs) -> None:
        super().__init__(**kwargs)
        self.nominal_V = nominal_V

    def show(self, snap: Snapshot) -> None:
        self.voltage_V = None if snap.battery_V is None else round(snap.battery_V, 2)
        self.current_A = None if snap.current_A is None else round(snap.current_A, 1)

    @property
    def low(self) -> bool:
        return self.voltage_V is not None and self.voltage_V < LOW_FRACTION * self.nominal_V

    def render(self) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        v = self.voltage_V
        if v is None:
            out.append("no SYS_STATUS yet", style="dim")
            return out
        style = "bold red" if self.low else "bold green"
        out.append(f"{v:5.2f} V", style=style)
        if self.current_A is not None:
            out.append(f"   {self.current_A:.1f} A")
        out.append("\n")
        width = max(self.size.width - 8, 4)
        frac = max(0.0, min(1.0, v / (self.nominal_V * 1.1)))
        filled = int(round(frac * width))
        out.append("█" * filled, style="red" if self.low else "green")
        out.append("░" * (width - filled), style="dim")
        out.append(f" {v / self.nominal_V * 100:3.0f}%")
        if self.low:
            out.append("\nLOW SUPPLY", style="bold red")
        return out
