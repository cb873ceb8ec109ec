"""Helpers shared by the screens: value formatting for tables, the recipe filter's options."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.screen import Screen
from textual.widgets import Select

from cell.store import Store
from cell.store.queries import recipe_names

OUTCOME_STYLE = {"success": "bold green", "failure": "bold red", "stopped": "yellow", "estopped": "bold magenta",
                 "aborted": "grey50", "running": "cyan"}


def outcome_text(outcome: str | None, *, labelled: bool = False, recorded: str | None = None) -> Text:
    """An outcome, coloured; a labelled one carries ✎ and, when the label changed it, the recorded outcome."""
    text = Text(outcome or "-", style=OUTCOME_STYLE.get(outcome or "", ""))
    if labelled:
        text.append(" ✎", style="bold cyan")
        if recorded and recorded != outcome:
            text.append(f" (was {recorded})", style="grey50")
    return text


def pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def short_value(v: Any) -> str:
    """A measurement for a table cell: numbers with 3 significant digits, short lists inline."""
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, (list, tuple)):
        if len(v) <= 6 and all(isinstance(x, (int, float)) for x in v):
            return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
        return f"[{len(v)} values]"
    text = str(v)
    return text if len(text) <= 24 else text[:21] + "..."


def measurements_text(m: dict[str, Any], limit: int = 4, max_chars: int = 56) -> str:
    """Up to ``limit`` scalar measurements as ``name=value`` within ``max_chars`` (``…`` marks what is left
    out, so a clipped cell never reads as a different number); pose vectors and long lists are skipped."""
    parts: list[str] = []
    more = False
    for k, v in m.items():
        if isinstance(v, (list, tuple, dict)) and not (isinstance(v, (list, tuple)) and len(v) <= 3):
            continue
        part = f"{k}={short_value(v)}"
        if len(parts) == limit or len(" ".join([*parts, part])) > max_chars:
            more = True
            break
        parts.append(part)
    return " ".join(parts) + (" …" if more else "")


def started_text(iso: str | None) -> str:
    """'2026-12-13T09:41:02.123+00:00' → '2026-12-13 09:41:02' (UTC)."""
    return "-" if not iso else iso[:19].replace("T", " ")


def refresh_recipe_options(screen: Screen, select: Select, store: Store) -> None:
    """Offer in ``select`` the recipes that have runs in ``store``, keeping the current choice while it still
    has runs. Quietly: no `Select.Changed`, which would make ``screen`` reload again."""
    names = recipe_names(store)
    current = select.value
    with screen.prevent(Select.Changed):
        select.set_options([(Text(n), n) for n in names])
        if current is not Select.NULL and current in names:
            select.value = current
