"""Widgets of the operator UI: the live tree, the event log, the camera preview, charts."""

from cell.ui.widgets.camera_preview import CameraPreview, half_block_text
from cell.ui.widgets.charts import DayBars, interval_bar
from cell.ui.widgets.event_log import EventLog
from cell.ui.widgets.title_bar import STATE_STYLE, TitleBar
from cell.ui.widgets.tree_view import STATUS_STYLE, LiveTree, TreeRow, tree_rows

__all__ = ["CameraPreview", "DayBars", "EventLog", "LiveTree", "STATE_STYLE", "STATUS_STYLE", "TitleBar", "TreeRow", "half_block_text",
           "interval_bar", "tree_rows"]
