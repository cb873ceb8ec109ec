"""The wall clock of a real cell: `advance` sleeps to hold the tick rate."""

from __future__ import annotations

import time

from cell.devices.base import Clock


class RealClock(Clock):
    def __init__(self) -> None:
        self._t0 = time.monotonic()
        self._next = self._t0

    def now(self) -> float:
        return time.monotonic() - self._t0

    def advance(self, dt: float) -> None:
        self._next += dt
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:  # fell behind: do not try to catch up with a burst of ticks
            self._next = time.monotonic()
