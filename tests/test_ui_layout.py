"""Every screen renders at 80×24 and at 200×50: the panes an operator needs are on screen with a usable size,
and the key bindings are in the footer. Also the half-block preview and the charts as plain functions."""

from __future__ import annotations

import numpy as np
import pytest
from textual.widgets import Footer
from textual.widgets._footer import FooterKey

from cell.ui.app import create_app
from cell.ui.widgets import CameraPreview, half_block_text, interval_bar
from ui_support import SimFactory, wait_for, write_recipes

# screen → (widget id, smallest width, smallest height) that must be visible on it
PANES = {
    "recipes": [("recipe-table", 30, 3), ("recipe-tree", 30, 1), ("recipe-title", 30, 1), ("start", 8, 1), ("trials", 5, 1)],
    "run": [("run-status", 60, 2), ("live-tree", 20, 3), ("run-attempts", 20, 2), ("preview", 20, 2),
            ("event-log", 60, 3)],
    "history": [("runs-table", 40, 3), ("run-summary", 40, 2), ("f-recipe", 10, 1), ("f-outcome", 10, 1)],
    "stats": [("by-recipe", 40, 2), ("stats-mode", 20, 1)],
}
KEYS = {"recipes": "g", "run": "e", "history": "w", "stats": "l"}


@pytest.mark.asyncio
@pytest.mark.parametrize("size", [(80, 24), (200, 50)])
async def test_every_screen_fits_the_terminal(tmp_path, monkeypatch, size):
    monkeypatch.setenv("COLORTERM", "truecolor")
    app = create_app(db=tmp_path / "cell.db", recipes_dir=write_recipes(tmp_path / "recipes"),
                     cell_factory=SimFactory(), realtime=False)
    async with app.run_test(size=size) as pilot:
        assert app.start(tmp_path / "recipes" / "quick.yaml")
        await wait_for(pilot, lambda: app.live.finished, what="the quick run")
        width, height = size
        for name, panes in PANES.items():
            await pilot.press(str(list(PANES).index(name) + 1))
            await pilot.pause()
            assert app.screen is app.get_screen(name)
            for wid, min_w, min_h in panes:
                region = app.screen.query_one(f"#{wid}").region
                assert region.x >= 0 and region.y >= 1 and region.right <= width and region.bottom <= height - 1, \
                    (name, wid, region)
                assert region.width >= min(min_w, width) and region.height >= min_h, (name, wid, region)
            footer = app.screen.query_one(Footer)
            assert footer.region.bottom == height
            keys = [k for k, b in app.screen.active_bindings.items() if b.binding.show]
            assert KEYS[name] in keys and "f9" in keys and "q" in keys
            shown = [fk.key for fk in footer.query(FooterKey) if 0 < fk.region.width and fk.region.right <= width]
            assert KEYS[name] in shown and "1" in shown, (name, shown)  # the screen's own keys come first
        preview = app.get_screen("run").query_one(CameraPreview)
        assert preview.note == "" and "▀" in preview.render().plain  # the sim's side camera frame, drawn


def test_half_blocks_put_the_upper_pixel_in_front_and_the_lower_behind():
    img = np.zeros((2, 4, 3), np.uint8)
    img[0] = (255, 0, 0)  # upper pixel row red
    img[1] = (0, 0, 255)  # lower pixel row blue
    text = half_block_text(img, cols=4, rows=1)  # 4×2 pixels: one row of cells
    assert text.plain == "▀▀▀▀"
    for span in text.spans:
        assert span.style.color.triplet == (255, 0, 0) and span.style.bgcolor.triplet == (0, 0, 255)
    # fitted with the aspect kept: 20×10 pixels into 10 columns → 10×5 square pixels → 3 rows of cells
    wide = np.zeros((10, 20, 3), np.uint8)
    assert half_block_text(wide, 10, 10).plain.split("\n") == ["▀" * 10] * 3


def test_interval_bar_shades_the_wilson_interval():
    bar = interval_bar(0.5, 0.25, 0.75, width=8).plain
    assert bar == "██▓▓▒▒··"
    assert interval_bar(None, 0.0, 1.0, width=4).plain == "▒▒▒▒"


@pytest.mark.asyncio
async def test_preview_says_why_not_on_a_terminal_without_colour(tmp_path, monkeypatch):
    monkeypatch.delenv("COLORTERM", raising=False)
    monkeypatch.setenv("TERM", "dumb")
    app = create_app(db=tmp_path / "cell.db", recipes_dir=write_recipes(tmp_path / "recipes"),
                     cell_factory=SimFactory(), realtime=False)
    async with app.run_test(size=(120, 40)) as pilot:
        assert app.start(tmp_path / "recipes" / "quick.yaml")
        await wait_for(pilot, lambda: app.live.finished, what="the quick run")
        preview = app.screen.query_one(CameraPreview)
        text = preview.render().plain
        assert "▀" not in text and "no colour support" in preview.note and preview.note in text
        assert preview.latest["side"].is_file()  # a frame exists; the terminal is what is missing
