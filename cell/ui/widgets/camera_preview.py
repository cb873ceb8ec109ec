"""The latest frame of a chosen camera, drawn with half-block characters (▀: fg = upper pixel, bg = lower).

A terminal cell is about twice as tall as it is wide, so one cell shows two vertically stacked pixels that
are close to square: the image is fitted into ``cols × 2·rows`` pixels with its aspect ratio kept
(area-averaged down-sampling, OpenCV ``INTER_AREA``). Where a preview cannot be shown — the terminal has
no colour, the pane is too small, the cell has no camera, no frame has been captured yet, the file cannot be
read — the widget says so in one line instead.

Frames come from the run's artifacts (the PNG a ``capture`` skill saved), not from the camera itself: the
UI never touches a device, and grabbing a simulated camera outside the tick loop would draw from the
world's random generator and change the run.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from rich.color import Color
from rich.style import Style
from rich.text import Text
from textual.widget import Widget

#: smallest pane (columns, rows) in which an image is drawn
MIN_COLS, MIN_ROWS = 8, 3


def half_block_text(rgb: np.ndarray, cols: int, rows: int) -> Text:
    """``rgb`` (H×W×3 uint8) fitted into ``cols``×``rows`` terminal cells as half-block characters."""
    h, w = rgb.shape[:2]
    scale = min(cols / w, 2 * rows / h)
    out_w = max(1, int(round(w * scale)))
    out_h = max(2, int(round(h * scale)))
    out_h += out_h % 2  # whole cells
    small = cv2.resize(rgb, (out_w, out_h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_NEAREST)
    text = Text(no_wrap=True, overflow="crop")
    for y in range(0, out_h, 2):
        if y:
            text.append("\n")
        top, bottom = small[y], small[y + 1]
        for x in range(out_w):
            t, b = top[x], bottom[x]
            text.append("▀", Style(color=Color.from_rgb(int(t[0]), int(t[1]), int(t[2])),
                                   bgcolor=Color.from_rgb(int(b[0]), int(b[1]), int(b[2]))))
    return text


class CameraPreview(Widget):
    """Preview of the latest frame of one of the cell's cameras, or of an image a skill drew (a perception
    overlay, the pull-test plot: a "view", named after its skill); `cycle_camera` chooses the next one."""

    DEFAULT_CSS = "CameraPreview { height: 1fr; text-wrap: nowrap; text-overflow: clip; }"

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.cameras: list[str] = []  # what `c` cycles through: the cell's cameras, then the views seen so far
        self.cell_cameras: set[str] = set()
        self.camera: str | None = None
        self.latest: dict[str, Path] = {}  # camera name → newest RGB artifact
        self.note: str = ""  # why no image is drawn ("" when one is)
        self._cache: tuple[Path, np.ndarray] | None = None
        self._drawn: tuple[tuple, Text] | None = None  # ((path, cols, rows), half-block text)

    def set_cameras(self, names: list[str]) -> None:
        self.cameras = list(names)
        self.cell_cameras = set(names)
        if self.camera not in self.cameras:
            self.camera = self.cameras[0] if self.cameras else None
        self.latest = {k: v for k, v in self.latest.items() if k in self.cameras}
        self.refresh()

    def set_frame(self, camera: str, path: str | Path) -> None:
        """A new frame of ``camera`` (or a new image of a view) was saved at ``path``."""
        if camera not in self.cameras:
            self.cameras.append(camera)
        if self.camera is None or self.camera not in self.latest:
            self.camera = camera  # show a frame rather than "no frame yet"; c still chooses
        self.latest[camera] = Path(path)
        self.refresh()

    def cycle_camera(self) -> str | None:
        if self.cameras:
            i = self.cameras.index(self.camera) if self.camera in self.cameras else -1
            self.camera = self.cameras[(i + 1) % len(self.cameras)]
            self.refresh()
        return self.camera

    def _image(self, path: Path) -> np.ndarray | None:
        if self._cache is not None and self._cache[0] == path:
            return self._cache[1]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            return None
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        self._cache = (path, rgb)
        return rgb

    def _why_not(self, cols: int, rows: int) -> str:
        system = self.app.console.color_system
        if system not in ("truecolor", "256", "windows"):
            return f"no preview: the terminal reports no colour support ({system or 'none'}); try TERM=xterm-256color"
        if not self.cameras:
            return "no preview: this cell has no cameras"
        if self.camera not in self.latest:
            return f"no frame from camera {self.camera!r} yet (a capture skill saves one)"
        if cols < MIN_COLS or rows < MIN_ROWS:
            return f"no preview: the pane is {cols}×{rows} cells; it needs {MIN_COLS}×{MIN_ROWS} (enlarge the terminal)"
        return ""

    def render(self) -> Text:
        cols, rows = self.content_size.width, self.content_size.height - 1  # first line: the caption
        caption = Text(no_wrap=True, overflow="crop")
        caption.append("camera " if self.camera is None or self.camera in self.cell_cameras else "view ",
                       style="grey50")
        caption.append(self.camera or "-", style="bold")
        if len(self.cameras) > 1:
            caption.append(f"  ({self.cameras.index(self.camera) + 1}/{len(self.cameras)}, c: next)", style="grey50")
        self.note = self._why_not(cols, rows)
        if not self.note:
            path = self.latest[self.camera]
            rgb = self._image(path)
            if rgb is None:
                self.note = f"no preview: cannot read {path.name}"
            else:
                caption.append(f"  {path.name}", style="grey50")
                caption.truncate(max(cols, 1), overflow="crop")
                key = (path, cols, rows)
                if self._drawn is None or self._drawn[0] != key:  # drawing the blocks is the costly part
                    self._drawn = (key, half_block_text(rgb, cols, rows))
                return Text("\n", no_wrap=True, overflow="crop").join([caption, self._drawn[1]])
        caption.truncate(max(cols, 1), overflow="crop")
        return Text("\n").join([caption, Text(self.note, style="italic grey50")])
