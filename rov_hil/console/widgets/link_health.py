"""Link health: heartbeat age, message rates, loss, bad data, command round trip, bytes."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from rov_hil.console.state import Snapshot
from rov_hil.link.records import LinkHealth

RATE_NAMES = (("ATTITUDE", "att"), ("SERVO_OUTPUT_RAW", "servo"), ("SCALED_PRESSURE2", "depth"),
              ("LOCAL_POSITION_NED", "pos"), ("HEARTBEAT", "hb"))


class LinkHealthPanel(Widget):
    health: reactive[tuple | None] = reactive(None)  # the rounded figures shown

    def show(self, snap: Snapshot) -> None:
        h: LinkHealth | None = snap.health
        if h is None:
            self.health = None
            return
        rates = tuple(round(h.rates_hz.get(k, 0.0)) for k, _ in RATE_NAMES)
        total = round(sum(h.rates_hz.values()))
        age = None if h.heartbeat_age_s is None else round(h.heartbeat_age_s, 1)
        rtt = None if h.command_rtt_s is None else round(h.command_rtt_s * 1000)
        self.health = (h.connected, age, h.link_lost, total, rates, h.received, h.lost, round(h.loss_pct, 1),
                       h.bad_bytes, h.crc_errors, h.signature_rejects, rtt, h.rx_bytes, h.tx_bytes, h.signed)
        self.set_class(h.link_lost, "-lost")

    def render(self) -> Text:
        out = Text(no_wrap=True, overflow="crop")
        if self.health is None:
            out.append("no link figures yet", style="dim")
            return out
        (connected, age, lost, total, rates, received, nlost, loss_pct, bad, crc, sig, rtt, rx, tx, signed) = (
            self.health
        )
        out.append("connected " if connected else "DISCONNECTED ", style="green" if connected else "bold red")
        out.append("signed " if signed else "unsigned ", style="bold green" if signed else "dim")
        age_txt = "never" if age is None else f"{age:.1f} s"
        out.append(f"heartbeat {age_txt}\n", style="bold red" if lost else "bold")
        out.append(f"rx {total} msg/s  " + " ".join(f"{short} {r}" for (_, short), r in zip(RATE_NAMES, rates)) + "\n")
        out.append(f"loss {loss_pct:.1f}% ({nlost} of {received + nlost})", style="yellow" if loss_pct > 1 else "")
        out.append(f"  bad bytes {bad}  crc {crc}  sig {sig}\n", style="yellow" if (bad or crc or sig) else "dim")
        out.append(
            ("cmd rtt —" if rtt is None else f"cmd rtt {rtt} ms") + f"   rx {rx // 1024} KiB  tx {tx // 1024} KiB",
            style="dim",
        )
        return out
