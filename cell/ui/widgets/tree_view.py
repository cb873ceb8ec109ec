"""The behaviour tree drawn as text, each node with its live status as a symbol and a colour.

Statuses are py_trees' values: ``RUNNING`` ▶ yellow, ``SUCCESS`` ✔ green, ``FAILURE`` ✘ red, ``INVALID``
(not ticked yet) · grey; a node that was running when the run was halted ■ magenta. Symbol *and* colour, so a monochrome terminal still tells them
apart. The running skill's feedback message is shown beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import py_trees
from rich.text import Text
from textual.widget import Widget

from skills.base import node_path
from skills.builder import node_label

#: status value → (symbol, rich style)
STATUS_STYLE: dict[str, tuple[str, str]] = {
    "RUNNING": ("▶", "bold yellow"),
    "SUCCESS": ("✔", "bold green"),
    "FAILURE": ("✘", "bold red"),
    "INVALID": ("·", "grey50"),
    # not a py_trees status: the UI's mark for a node that was RUNNING when a stop / e-stop / fault halted it
    "INTERRUPTED": ("■", "bold magenta"),
}


@dataclass(frozen=True)
class TreeRow:
    """One node of the drawing: its path (as in the run log), its tree-glyph prefix and its label."""

    path: str
    prefix: str
    label: str
    is_skill: bool


def tree_rows(root: py_trees.behaviour.Behaviour) -> list[TreeRow]:
    """The nodes of ``root`` in drawing order (pre-order) with ├──/└── prefixes."""
    from skills.base import Skill

    rows: list[TreeRow] = []

    def walk(node, prefix: str, is_last: bool, is_root: bool) -> None:
        if is_root:
            rows.append(TreeRow(node_path(node), "", node_label(node), isinstance(node, Skill)))
            child_prefix = ""
        else:
            rows.append(TreeRow(node_path(node), prefix + ("└─ " if is_last else "├─ "), node_label(node),
                                isinstance(node, Skill)))
            child_prefix = prefix + ("   " if is_last else "│  ")
        for i, child in enumerate(node.children):
            walk(child, child_prefix, i == len(node.children) - 1, False)

    walk(root, "", True, True)
    return rows


class LiveTree(Widget):
    """The tree with node statuses; `show` sets the nodes, `set_statuses` the latest statuses and messages.

    A status update repaints only this widget (``refresh()`` without layout): its height changes only when
    a new tree is shown, and lines wider than the pane end in an ellipsis.
    """

    DEFAULT_CSS = "LiveTree { width: 100%; height: auto; text-wrap: nowrap; text-overflow: ellipsis; }"

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.rows: list[TreeRow] = []
        self.statuses: dict[str, str] = {}
        self.messages: dict[str, str] = {}

    def show(self, rows: list[TreeRow]) -> None:
        self.rows = rows
        self.statuses = {}
        self.messages = {}
        self.refresh(layout=True)

    def set_statuses(self, statuses: dict[str, str], messages: dict[str, str]) -> None:
        self.statuses = dict(statuses)
        self.messages = dict(messages)
        self.refresh()

    def get_content_height(self, container, viewport, width: int) -> int:
        return max(1, len(self.rows))

    def render(self) -> Text:
        return self.render_text()

    def status_of(self, path: str) -> str:
        return self.statuses.get(path, "INVALID")

    def render_text(self) -> Text:
        text = Text(no_wrap=True, overflow="ellipsis")
        if not self.rows:
            text.append("no tree (pick a recipe and start it)", style="italic grey50")
            return text
        for i, row in enumerate(self.rows):
            status = self.statuses.get(row.path, "INVALID")
            symbol, style = STATUS_STYLE.get(status, ("?", "magenta"))
            if i:
                text.append("\n")
            text.append(row.prefix, style="grey50")
            text.append(f"{symbol} ", style=style)
            text.append(row.label, style=style if status != "INVALID" else ("" if row.is_skill else "bold"))
            message = self.messages.get(row.path)
            if message and status == "RUNNING":
                text.append(f"  — {message}", style="italic cyan")
        return text

