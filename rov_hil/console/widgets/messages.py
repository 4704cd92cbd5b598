"""The message log: STATUSTEXT from the vehicle and the console's own events (link loss,
failsafes, commands and their answers), newest at the bottom, coloured by severity."""

from __future__ import annotations

import time

from rich.text import Text
from textual.widgets import RichLog

from rov_hil.console.state import Snapshot

SEVERITY = {0: "EMERG", 1: "ALERT", 2: "CRIT", 3: "ERROR", 4: "WARN", 5: "NOTE", 6: "INFO", 7: "DEBUG"}


def severity_style(sev: int) -> str:
    if sev <= 2:
        return "bold white on red"
    if sev == 3:
        return "bold red"
    if sev == 4:
        return "yellow"
    if sev == 5:
        return "cyan"
    return ""


class MessageLog(RichLog):
    can_focus = False  # the arrow keys pilot the vehicle; they must never scroll the log

    def __init__(self, **kwargs) -> None:
        super().__init__(max_lines=500, wrap=False, markup=False, highlight=False, **kwargs)
        self.shown_seq = 0  # log lines written so far

    def show(self, snap: Snapshot) -> None:
        new = snap.message_seq - self.shown_seq
        if new <= 0:
            return
        for line in snap.messages[-min(new, len(snap.messages)):]:
            stamp = time.strftime("%H:%M:%S", time.localtime(time.time() - (time.monotonic() - line.t_wall_s)))
            text = Text(no_wrap=True)
            text.append(stamp + " ", style="dim")
            text.append(f"{SEVERITY.get(line.severity, '?'):<5}", style=severity_style(line.severity))
            text.append(" " + ("" if line.source == "vehicle" else "» ") + line.text)
            self.write(text)
        self.shown_seq = snap.message_seq
