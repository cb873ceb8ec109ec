"""The one-line title of every screen: app, screen name, the run log in use, the cell state."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import Static

STATE_STYLE = {"running": "bold green", "paused": "bold yellow", "estopped": "bold white on red",
               "faulted": "bold white on dark_orange", "idle": "bold", "offline": "grey50"}


class TitleBar(Static):
    """``harnesscell · <screen>`` on the left, the cell state and the log path after it; refreshed twice a second."""

    DEFAULT_CSS = "TitleBar { height: 1; background: $panel; padding: 0 1; }"

    def __init__(self, screen_name: str) -> None:
        super().__init__("", classes="title-bar")
        self.screen_name = screen_name

    def on_mount(self) -> None:
        self.redraw()
        self.set_interval(0.5, self.redraw)

    def redraw(self) -> None:
        app = self.app
        state = app.lifecycle.state
        text = Text(no_wrap=True, overflow="ellipsis")
        text.append("harnesscell", style="bold")
        text.append(f" · {self.screen_name}   ", style="bold cyan")
        text.append("cell ")
        text.append(f" {state} ", style=STATE_STYLE.get(state, "bold"))
        text.append(f"   {app.reader.path}", style="grey50")
        self.update(text)
