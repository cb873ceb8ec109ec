"""Small text charts: a success-rate bar with its Wilson interval, and success per day as vertical bars."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import Static

BLOCKS = " ▁▂▃▄▅▆▇█"


def interval_bar(rate: float | None, lo: float, hi: float, width: int = 20) -> Text:
    """``rate`` as a bar over ``width`` cells with its 95 % interval [lo, hi] shaded around the end.

    ``█`` below lo, ``▓`` from lo up to the rate, ``▒`` from the rate up to hi, ``·`` above hi.
    """
    text = Text(no_wrap=True)
    for i in range(width):
        x = (i + 0.5) / width
        if rate is not None and x <= rate:
            text.append("█" if x < lo else "▓", style="green")
        elif x <= hi:
            text.append("▒", style="green")
        else:
            text.append("·", style="grey35")
    return text


class DayBars(Static):
    """Success rate per day as a vertical bar per day (height = rate), with the day's n underneath.

    ``rows`` are `cell.store.queries.stats(by="day")` rows (``day``, ``runs``, ``successes``, ``rate``);
    several recipes on one day are summed.
    """

    def __init__(self, *, height: int = 5, id: str | None = None, classes: str | None = None) -> None:
        super().__init__("", id=id, classes=classes)
        self.bar_height = height
        self.days: list[tuple[str, int, int]] = []  # (day, successes, runs)

    def set_rows(self, rows: list[dict]) -> None:
        per_day: dict[str, list[int]] = {}
        for r in rows:
            k, n = per_day.setdefault(r["day"], [0, 0]), int(r["runs"])
            k[0] += int(r["successes"])
            k[1] += n
        self.days = [(day, k, n) for day, (k, n) in sorted(per_day.items())]
        self.update(self.render_chart())

    def render_chart(self) -> Text:
        if not self.days:
            return Text("no finished runs yet", style="italic grey50")
        width = 3  # cells per day: "██ "
        text = Text(no_wrap=True)
        levels = self.bar_height * 8
        for row in range(self.bar_height, 0, -1):
            text.append("100%" if row == self.bar_height else ("  0%" if row == 1 else "    "), style="grey50")
            text.append("│", style="grey50")
            for _, k, n in self.days:
                filled = round(levels * k / n) - (row - 1) * 8
                ch = BLOCKS[max(0, min(8, filled))]
                text.append(ch * (width - 1) + " ", style="green")
            text.append("\n")
        text.append("    └" + "─" * (width * len(self.days)) + "\n", style="grey50")
        text.append("  n  ", style="grey50")
        for _, _, n in self.days:
            text.append(f"{n:<{width}}"[:width])
        first, last = self.days[0][0], self.days[-1][0]
        text.append(f"\n     {first}" + (f" … {last}" if last != first else "") + f"  ({len(self.days)} day(s))",
                    style="grey50")
        return text
