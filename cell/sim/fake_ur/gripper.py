"""The fake controller's Robotiq 2F gripper as the URCap socket (port 63352) presents it.

Registers (Robotiq's names): ACT activate, GTO go-to, ATR automatic release, ARD release direction,
FOR force, SPE speed, POS position (0 open … 255 closed); read-only STA (0 reset, 1 activating, 3 active),
PRE (echo of the requested position), OBJ (0 moving, 1 object found while opening, 2 object found while
closing, 3 at the requested position), FLT (fault code, 0 none).

Fingers move at a speed set by SPE (`MIN_SPEED`…`MAX_SPEED` of stroke per second); an object of a set width
between the fingers stops a closing move where the opening equals that width (OBJ 2). Faults: a move
requested while not activated raises FLT 7 (as the real gripper does); `fault` injects any other code.
"""

from __future__ import annotations

import threading
import time

STROKE = 0.085  # m, 2F-85 opening at POS 0
MIN_SPEED, MAX_SPEED = 0.02, 0.15  # m/s at SPE 0 and 255
FLT_NOT_ACTIVATED = 0x07


class RobotiqModel:
    def __init__(self, activation_time: float = 0.2):
        self.lock = threading.RLock()
        self.activation_time = activation_time
        self.vars = {"ACT": 0, "GTO": 0, "ATR": 0, "ARD": 0, "FOR": 0, "SPE": 0, "PRE": 0, "FLT": 0}
        self.pos = 0.0  # current position in register units (float while moving)
        self.target = 0.0
        self.t_last = time.monotonic()
        self.activated_at: float | None = None
        self.sta = 0
        self.obj = 3
        self.object_width: float | None = None  # m; None = nothing between the fingers

    @staticmethod
    def width_to_pos(width: float) -> float:
        return max(0.0, min(255.0, 255.0 * (1.0 - width / STROKE)))

    @staticmethod
    def pos_to_width(pos: float) -> float:
        return STROKE * (1.0 - pos / 255.0)

    def _update(self) -> None:
        now = time.monotonic()
        dt, self.t_last = now - self.t_last, now
        if self.activated_at is not None and self.sta == 1 and now - self.activated_at >= self.activation_time:
            self.sta = 3
            self.pos = self.target = 0.0
            self.obj = 3
        if self.sta != 3 or not self.vars["GTO"] or self.vars["FLT"]:
            return
        if self.pos == self.target:
            return
        speed = MIN_SPEED + (MAX_SPEED - MIN_SPEED) * self.vars["SPE"] / 255.0
        step = speed * dt / STROKE * 255.0
        direction = 1.0 if self.target > self.pos else -1.0
        new = self.pos + direction * step
        blocked_at = None if self.object_width is None else self.width_to_pos(self.object_width)
        if direction > 0 and blocked_at is not None and self.pos <= blocked_at <= min(new, self.target):
            self.pos, self.target, self.obj = blocked_at, blocked_at, 2
            return
        if (direction > 0 and new >= self.target) or (direction < 0 and new <= self.target):
            self.pos, self.obj = self.target, 3
        else:
            self.pos, self.obj = new, 0

    def get(self, name: str) -> int | None:
        with self.lock:
            self._update()
            if name == "POS":
                return int(round(self.pos))
            if name == "STA":
                return self.sta
            if name == "OBJ":
                return self.obj
            return self.vars.get(name)

    def set(self, assignments: list[tuple[str, int]]) -> bool:
        """Apply ``SET`` assignments; False when a name is unknown or read-only."""
        with self.lock:
            self._update()
            for name, value in assignments:
                if name not in ("ACT", "GTO", "ATR", "ARD", "FOR", "SPE", "POS"):
                    return False
            for name, value in assignments:
                value = max(0, min(255, int(value)))
                if name == "POS":
                    self.vars["PRE"] = value
                    continue
                if name == "ACT":
                    if value == 0:
                        self.sta, self.activated_at = 0, None
                        self.vars["FLT"] = 0 if self.vars["FLT"] == FLT_NOT_ACTIVATED else self.vars["FLT"]
                    elif self.vars["ACT"] == 0:
                        self.sta, self.activated_at = 1, time.monotonic()
                self.vars[name] = value
            if any(name == "GTO" and value for name, value in assignments):  # an action request
                if self.sta != 3:
                    self.vars["FLT"] = FLT_NOT_ACTIVATED
                elif not self.vars["FLT"]:
                    self.target = float(self.vars["PRE"])
                    if self.target != self.pos:
                        self.obj = 0
            return True

    def fault(self, code: int) -> None:
        with self.lock:
            self._update()
            self.vars["FLT"] = int(code)
            self.target = self.pos

    def set_object(self, width: float | None) -> None:
        with self.lock:
            self.object_width = width

    def width(self) -> float:
        with self.lock:
            self._update()
            return self.pos_to_width(self.pos)
