"""Thrusters: each relay's state (reverse / off / forward), its PWM and voltage; the demand;
each physical relay's operation count and rate (ENABLE and REVERSE per thruster)."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import THRUSTER_NAMES, RelayWear, Snapshot
from rov_hil.core.wear import RELAY_NAMES
from rov_hil.telemetry import ManualControl

# what +1 means for each thruster (ROV-LINK.md: port/starboard push forward, vertical pushes down)
POSITIVE = {"port": "FWD", "starboard": "FWD", "vertical": "DOWN"}
NEGATIVE = {"port": "REV", "starboard": "REV", "vertical": "UP"}
SHORT = {"port": "port", "starboard": "stbd", "vertical": "vert"}


class ThrusterPanel(Widget):
    servo_us: reactive[tuple[int, int, int] | None] = reactive(None)
    volts: reactive[tuple[float, float, float] | None] = reactive(None)
    demand: reactive[ManualControl | None] = reactive(None)
    gain: reactive[float] = reactive(1.0)
    wear: reactive[RelayWear | None] = reactive(None)

    def show(self, snap: Snapshot, gain: float | None = None) -> None:
        self.servo_us = snap.servo_us
        v = snap.thruster_voltages_V
        self.volts = None if v is None else tuple(round(x, 1) for x in v)
        self.demand = snap.demand
        w = snap.relay_wear
        # rounded to what is shown, so the panel repaints only when a figure changes
        self.wear = None if w is None else RelayWear(w.counts, tuple(round(r) for r in w.per_min), w.lifetime,
                                                     w.warning, w.warn_h)
        if gain is not None:
            self.gain = gain

    def render(self) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        if self.servo_us is None:
            out.append("no SERVO_OUTPUT_RAW yet\n", style="dim")
        else:
            for i, name in enumerate(THRUSTER_NAMES):
                us = self.servo_us[i]
                level = 1 if us > 1700 else -1 if us < 1300 else 0
                out.append(f"{SHORT[name]:<5}")
                if level > 0:
                    out.append(f"▶{POSITIVE[name]:<4}", style="bold black on green")
                elif level < 0:
                    out.append(f"◀{NEGATIVE[name]:<4}", style="bold black on dark_orange")
                else:
                    out.append(" off ", style="dim on grey15")
                volt = "" if self.volts is None else f" {self.volts[i]:+5.1f}V"
                out.append(f" {us:4d}µs{volt}\n")
        d = self.demand
        if d is None:
            out.append("demand  —\n", style="dim")
        else:
            out.append(f"fwd{d.x:+5d} up{d.z - 500:+4d} yaw{d.r:+5d}\n", style="cyan")
        out.append(f"pilot gain {self.gain:.1f}", style="bold cyan")
        w = self.wear
        if w is not None:
            out.append("\nrelay ops " + ("(lifetime)" if w.lifetime else "(this flight)") + "  /min\n", style="dim")
            for name in THRUSTER_NAMES:
                en, rev = RELAY_NAMES.index(f"{name[0].upper()}_EN"), RELAY_NAMES.index(f"{name[0].upper()}_REV")
                out.append(f"{SHORT[name]:<5}EN {w.counts[en]:>7d} {w.per_min[en]:>4.0f}  "
                           f"REV {w.counts[rev]:>7d} {w.per_min[rev]:>4.0f}\n")
            if w.warning:
                out.append(w.warning, style="bold black on dark_orange")
        return out
