"""The cell's state machine (transitions): what the cell may do next, and why not.

::

    offline --connect--> idle --start--> running --pause--> paused --resume--> running
    running/paused --finish--> idle          idle --disconnect--> offline
    any --fault--> faulted                   any --estop--> estopped
    faulted/estopped --reset--> idle

A fault while e-stopped leaves the cell e-stopped (the stronger state). There is no way out of
``faulted``/``estopped`` except ``reset`` — disconnecting and reconnecting does not clear an e-stop.
Illegal triggers raise `LifecycleError` with one line that says what to do, e.g.
``cannot start: the cell is estopped; reset it first``.

The machine is locked (`transitions.extensions.LockedMachine`): the runner's thread and a UI thread may
trigger it concurrently. Listeners added with `on_change` are called (old, new, trigger) after each change,
until `remove_listener` takes them off (a lifecycle outlives the runners that listen to it).
"""

from __future__ import annotations

from collections.abc import Callable

from transitions import MachineError
from transitions.extensions import LockedMachine

from cell.errors import LifecycleError

STATES = ("offline", "idle", "running", "paused", "faulted", "estopped")

_TRANSITIONS = [
    {"trigger": "connect", "source": "offline", "dest": "idle"},
    {"trigger": "disconnect", "source": "idle", "dest": "offline"},
    {"trigger": "start", "source": "idle", "dest": "running"},
    {"trigger": "pause", "source": "running", "dest": "paused"},
    {"trigger": "resume", "source": "paused", "dest": "running"},
    {"trigger": "finish", "source": ["running", "paused"], "dest": "idle"},
    {"trigger": "fault", "source": ["offline", "idle", "running", "paused", "faulted"], "dest": "faulted"},
    {"trigger": "fault", "source": "estopped", "dest": None},  # internal: stays e-stopped
    {"trigger": "estop", "source": "*", "dest": "estopped"},
    {"trigger": "reset", "source": ["faulted", "estopped"], "dest": "idle"},
]

TRIGGERS = ("connect", "disconnect", "start", "pause", "resume", "finish", "fault", "estop", "reset")


def _hint(trigger: str, state: str) -> str:
    """What the operator should do to make ``trigger`` legal from ``state``."""
    if state in ("estopped", "faulted"):
        return "reset it first"
    if state == "offline":
        return "connect it first"
    if state == "running":
        return {"start": "stop the current run first", "resume": "it is not paused",
                "disconnect": "stop the run first", "reset": "nothing to reset"}.get(trigger, "stop the run first")
    if state == "paused":
        return {"start": "resume or stop the paused run first", "pause": "it is already paused",
                "disconnect": "stop the run first", "reset": "nothing to reset"}.get(trigger, "resume it first")
    if state == "idle":
        return {"pause": "nothing is running", "resume": "nothing is paused", "finish": "nothing is running",
                "reset": "nothing to reset", "connect": "it is already connected"}.get(trigger, "start a run first")
    return "see docs/cli.md"


class _Model:
    """What the machine drives (kept apart so its generated trigger methods do not shadow ours)."""

    state: str


class CellLifecycle:
    """The state of one cell. ``state`` is one of `STATES`; triggers are methods of the same names."""

    def __init__(self, initial: str = "offline"):
        if initial not in STATES:
            raise LifecycleError(f"unknown cell state {initial!r}; use one of {', '.join(STATES)}")
        self._listeners: list[Callable[[str, str, str], None]] = []
        self._model = _Model()
        self._machine = LockedMachine(model=self._model, states=list(STATES), transitions=_TRANSITIONS,
                                      initial=initial, auto_transitions=False, ignore_invalid_triggers=False,
                                      after_state_change=self._notify, send_event=True)

    @property
    def state(self) -> str:
        return self._model.state

    def on_change(self, listener: Callable[[str, str, str], None]) -> None:
        """Call ``listener(old_state, new_state, trigger)`` after every transition (from the triggering thread)."""
        self._listeners.append(listener)

    def remove_listener(self, listener: Callable[[str, str, str], None]) -> None:
        """Stop calling ``listener`` (one added with `on_change`); a listener not added, or already removed, is
        ignored, so a caller may remove it on every way out."""
        try:
            self._listeners.remove(listener)
        except ValueError:
            pass

    def _notify(self, event) -> None:
        old = event.transition.source
        new = self.state
        if old != new:
            for listener in list(self._listeners):
                listener(old, new, event.event.name)

    def _trigger(self, name: str) -> bool:
        try:
            return self._model.trigger(name)
        except MachineError:
            raise LifecycleError(f"cannot {name}: the cell is {self.state}; {_hint(name, self.state)}") from None

    def can(self, trigger: str) -> bool:
        """True when ``trigger`` is legal in the current state."""
        return trigger in self._machine.get_triggers(self.state)

    def connect(self) -> bool:
        """offline → idle: the cell's devices are open."""
        return self._trigger("connect")

    def disconnect(self) -> bool:
        """idle → offline."""
        return self._trigger("disconnect")

    def start(self) -> bool:
        """idle → running: a trial begins."""
        return self._trigger("start")

    def pause(self) -> bool:
        """running → paused: ticking stops (a simulated clock does not advance)."""
        return self._trigger("pause")

    def resume(self) -> bool:
        """paused → running."""
        return self._trigger("resume")

    def finish(self) -> bool:
        """running/paused → idle: the trial ended (success, failure or stop)."""
        return self._trigger("finish")

    def fault(self) -> bool:
        """any → faulted: a device reported a fault (stays estopped if estopped)."""
        return self._trigger("fault")

    def estop(self) -> bool:
        """any → estopped."""
        return self._trigger("estop")

    def reset(self) -> bool:
        """faulted/estopped → idle, after the operator has made the cell safe."""
        return self._trigger("reset")

    def __repr__(self) -> str:
        return f"CellLifecycle(state={self.state!r})"
