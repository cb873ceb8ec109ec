"""Typed messages of the operator UI, posted upward: runner thread → app, widgets/screens → app.

The runner calls its ``on_event`` callback from its own thread; the app wraps each `cell.runner` event in one
of the messages below and posts it with `post_message`, which Textual documents as thread-safe and which
does not block — the tick loop never waits on the UI. Ticks are thinned on the way (only ticks in which a
node changed status, plus at most one every `cell.ui.app.TICK_MESSAGE_S`), so a fast simulated run cannot
flood the message queue.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from textual.message import Message

from cell.runner import AttemptFinished, StateChanged, Tick, TrialEnded, TrialStarted


class RunnerMessage(Message):
    """Base of the messages that carry a runner event; ``token`` names the batch (stale batches are ignored)."""

    def __init__(self, token: int) -> None:
        super().__init__()
        self.token = token


class TrialStartedMessage(RunnerMessage):
    def __init__(self, token: int, event: TrialStarted) -> None:
        super().__init__(token)
        self.event = event


class TickMessage(RunnerMessage):
    def __init__(self, token: int, event: Tick, changed: tuple[tuple[str, str, str | None], ...]) -> None:
        super().__init__(token)
        self.event = event
        #: every status change since the previous TickMessage (thinned ticks are merged here)
        self.changed = changed


class AttemptMessage(RunnerMessage):
    def __init__(self, token: int, event: AttemptFinished) -> None:
        super().__init__(token)
        self.event = event


class TrialEndedMessage(RunnerMessage):
    def __init__(self, token: int, event: TrialEnded) -> None:
        super().__init__(token)
        self.event = event


class BatchFinished(RunnerMessage):
    """The worker's `Runner.run` returned (``summary``) or raised a `CellError` (``error``, one line)."""

    def __init__(self, token: int, summary: dict[str, Any] | None = None, error: str | None = None) -> None:
        super().__init__(token)
        self.summary = summary
        self.error = error


class CellStateChanged(Message):
    """The cell lifecycle changed state (posted from whichever thread triggered it)."""

    def __init__(self, event: StateChanged) -> None:
        super().__init__()
        self.event = event


class StartRequested(Message):
    """The recipes screen asks the app to run ``path`` for ``trials`` trials with batch ``seed``, its parameters
    replaced by ``overrides``."""

    def __init__(self, path: Path, trials: int | None, seed: int, realtime: bool,
                 overrides: dict[str, Any] | None = None) -> None:
        super().__init__()
        self.path = path
        self.trials = trials
        self.seed = seed
        self.realtime = realtime
        self.overrides = overrides or {}


class LabelSaved(Message):
    """An operator label was written for run ``run_id`` (history → app: refresh stats and recipe rates)."""

    def __init__(self, run_id: int, label_id: int) -> None:
        super().__init__()
        self.run_id = run_id
        self.label_id = label_id
