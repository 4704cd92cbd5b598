"""The help screen: every key, and how a held key becomes a demand."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static

from rov_hil.console.screens.keys import HOLD_NOTE, help_rows


class HelpScreen(ModalScreen[None]):
    BINDINGS = [Binding("escape,question_mark,f1,q", "dismiss_help", "close help")]  # noqa: RUF012

    def __init__(self, extra: list | None = None) -> None:
        """extra: more (section, [KeyHelp]) rows after the keys (the gamepad's mapping)."""
        super().__init__()
        self.extra = list(extra or [])

    def compose(self) -> ComposeResult:
        table = Table(show_header=False, box=None, padding=(0, 2))
        table.add_column(style="bold cyan", no_wrap=True)
        table.add_column()
        for section, rows in help_rows() + self.extra:
            table.add_row(Text(section, style="bold underline"), "")
            for row in rows:
                table.add_row(row.keys, row.what)
            table.add_row("", "")
        with VerticalScroll(id="help-box"):
            yield Static("Keys", id="help-title")
            yield Static(table, id="help-table")
            yield Static(HOLD_NOTE, id="help-note")
            yield Static("Esc closes this help.", id="help-close")

    def action_dismiss_help(self) -> None:
        self.dismiss(None)
