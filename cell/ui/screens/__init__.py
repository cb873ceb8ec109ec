"""One screen per mode of the operator UI."""

from cell.ui.screens.history import AnnotateScreen, HistoryScreen
from cell.ui.screens.recipes import RecipesScreen
from cell.ui.screens.run import RunScreen
from cell.ui.screens.stats import StatsScreen

__all__ = ["AnnotateScreen", "HistoryScreen", "RecipesScreen", "RunScreen", "StatsScreen"]
