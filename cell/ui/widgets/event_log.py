"""The run's event log: node status changes, attempts, trial starts and ends, cell state changes."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import RichLog

from cell.ui.widgets.tree_view import STATUS_STYLE


class EventLog(RichLog):
    """A scrolling log (newest at the bottom, the last `MAX_LINES` kept); ``lines_written`` counts entries."""

    MAX_LINES = 1000

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes, max_lines=self.MAX_LINES, wrap=False, markup=False,
                         auto_scroll=True)
        self.entries: list[str] = []  # plain text of every entry (tests, copy-paste)

    def add(self, t: float | None, what: str, status: str | None = None, message: str | None = None) -> None:
        """One line: ``[t s] what STATUS message`` (t = cell-clock seconds of the trial)."""
        line = Text(no_wrap=True)
        if t is not None:
            line.append(f"{t:8.2f} s ", style="grey50")
        line.append(what)
        if status:
            symbol, style = STATUS_STYLE.get(status, ("•", "bold"))
            line.append(f" {symbol} {status.lower()}", style=style)
        if message:
            line.append(f"  {message}", style="italic")
        self.entries.append(line.plain)
        del self.entries[:-self.MAX_LINES]
        self.write(line)
