"""The cell state machine: legal paths, refused triggers with their one-line reasons, listeners, threads."""

import threading

import pytest

from cell.errors import LifecycleError
from cell.lifecycle import STATES, CellLifecycle


def test_normal_path_offline_idle_running_paused_idle_offline():
    lc = CellLifecycle()
    seen = []
    lc.on_change(lambda old, new, trig: seen.append((old, new, trig)))
    assert lc.state == "offline"
    lc.connect()
    lc.start()
    lc.pause()
    lc.resume()
    lc.pause()
    lc.finish()
    lc.disconnect()
    assert lc.state == "offline"
    assert seen == [("offline", "idle", "connect"), ("idle", "running", "start"), ("running", "paused", "pause"),
                    ("paused", "running", "resume"), ("running", "paused", "pause"), ("paused", "idle", "finish"),
                    ("idle", "offline", "disconnect")]


@pytest.mark.parametrize("state", STATES)
def test_estop_from_every_state_and_reset_to_idle(state):
    lc = CellLifecycle(initial=state)
    lc.estop()
    assert lc.state == "estopped"
    lc.reset()
    assert lc.state == "idle"


@pytest.mark.parametrize("state", [s for s in STATES if s != "estopped"])
def test_fault_from_every_state_but_estopped(state):
    lc = CellLifecycle(initial=state)
    lc.fault()
    assert lc.state == "faulted"


def test_fault_while_estopped_stays_estopped():
    lc = CellLifecycle(initial="estopped")
    seen = []
    lc.on_change(lambda *a: seen.append(a))
    lc.fault()
    assert lc.state == "estopped" and seen == []


@pytest.mark.parametrize("initial, trigger, message", [
    ("estopped", "start", "cannot start: the cell is estopped; reset it first"),
    ("faulted", "start", "cannot start: the cell is faulted; reset it first"),
    ("offline", "start", "cannot start: the cell is offline; connect it first"),
    ("running", "start", "cannot start: the cell is running; stop the current run first"),
    ("idle", "resume", "cannot resume: the cell is idle; nothing is paused"),
    ("idle", "pause", "cannot pause: the cell is idle; nothing is running"),
    ("paused", "pause", "cannot pause: the cell is paused; it is already paused"),
    ("idle", "reset", "cannot reset: the cell is idle; nothing to reset"),
    ("estopped", "disconnect", "cannot disconnect: the cell is estopped; reset it first"),
    ("estopped", "connect", "cannot connect: the cell is estopped; reset it first"),
])
def test_illegal_transitions_are_refused_with_a_clear_line(initial, trigger, message):
    lc = CellLifecycle(initial=initial)
    with pytest.raises(LifecycleError) as e:
        getattr(lc, trigger)()
    assert str(e.value) == message
    assert lc.state == initial  # nothing changed
    assert not lc.can(trigger)


def test_an_estop_cannot_be_cleared_by_reconnecting():
    lc = CellLifecycle(initial="estopped")
    for trigger in ("disconnect", "connect", "start", "resume", "finish"):
        with pytest.raises(LifecycleError):
            getattr(lc, trigger)()
    assert lc.state == "estopped"


def test_unknown_initial_state():
    with pytest.raises(LifecycleError, match="unknown cell state 'flying'"):
        CellLifecycle(initial="flying")


def test_concurrent_triggers_keep_the_machine_consistent():
    lc = CellLifecycle(initial="running")
    errors = []
    seen = []
    lc.on_change(lambda old, new, trig: seen.append((old, new)))

    def flip():
        for _ in range(200):
            try:
                lc.pause()
            except LifecycleError:
                errors.append("pause")
            try:
                lc.resume()
            except LifecycleError:
                errors.append("resume")

    threads = [threading.Thread(target=flip) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert lc.state in ("running", "paused")
    # every recorded change is a legal edge, and consecutive changes chain (no lost or torn transition)
    for (old, new), (old2, _) in zip(seen, seen[1:]):
        assert (old, new) in {("running", "paused"), ("paused", "running")}
        assert new == old2


def test_a_removed_listener_is_not_called_and_removing_twice_is_harmless():
    lc = CellLifecycle()
    kept, dropped = [], []

    def keep(old, new, trig):
        kept.append(trig)

    def drop(old, new, trig):
        dropped.append(trig)

    lc.on_change(keep)
    lc.on_change(drop)
    lc.connect()
    lc.remove_listener(drop)
    lc.remove_listener(drop)  # already gone: ignored
    lc.start()
    assert kept == ["connect", "start"] and dropped == ["connect"]
