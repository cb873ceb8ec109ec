"""The operator of a real cell: asks the human at the cell to secure an inserted wire, and waits for the answer.

`ConsoleOperator.secure` puts one question — "secure the wire in <hole> with the screwdriver, then confirm" —
to a handler: by default the terminal (stdin; with ``timeout_s`` an unanswered question counts as "no"), or
whatever a UI registers with `ConsoleOperator.set_handler` (the TUI shows a dialog; the handler is called
from the runner's thread and must block until the operator answers). With no terminal and no handler the
answer is "no", so an unattended run fails the step instead of waiting forever.
"""

from __future__ import annotations

import select
import sys
import threading
from collections.abc import Callable
from typing import ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field

from cell.config import CellConfig, DeviceSpec
from cell.devices.base import Operator
from cell.devices.options import parse_options

Handler = Callable[[str], bool]


class ConsoleConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    type: Literal["console"]
    prompt: str = Field("Secure the wire in {hole} with the screwdriver, then confirm",
                        description="question shown to the operator; {hole} is replaced by the hole's name")
    timeout_s: float | None = Field(None, gt=0, description="seconds to wait for an answer (None: no limit)")


def ask_stdin(question: str, timeout_s: float | None = None, stream=None, out=None) -> bool:
    """Ask on the terminal; True only for an answer starting with 'y'. No terminal or no answer in time → False."""
    stream = stream or sys.stdin
    out = out or sys.stderr
    if stream is None or stream.closed or not stream.isatty():
        print(f"operator: {question} — no terminal to ask on; answering no", file=out)
        return False
    print(f"{question} [y/N]: ", end="", file=out, flush=True)
    if timeout_s is not None:
        ready, _, _ = select.select([stream], [], [], timeout_s)
        if not ready:
            print(f"\noperator: no answer within {timeout_s:g} s; answering no", file=out)
            return False
    line = stream.readline()
    return line.strip().lower().startswith("y")


class ConsoleOperator(Operator):
    """`Operator` that asks a human (see the module docstring)."""

    _handler: ClassVar[Handler | None] = None
    _lock: ClassVar[threading.Lock] = threading.Lock()

    def __init__(self, cfg: ConsoleConfig | None = None):
        self.cfg = cfg or ConsoleConfig(type="console")
        self.answers: list[tuple[str, bool]] = []  # (hole, answer): what was asked in this cell's life

    @classmethod
    def set_handler(cls, handler: Handler | None) -> None:
        """Route every operator question to ``handler(question) -> bool`` (None: back to the terminal)."""
        with cls._lock:
            cls._handler = handler

    def status(self) -> str:
        via = "the UI" if type(self)._handler is not None else "the terminal"
        limit = f", {self.cfg.timeout_s:g} s to answer" if self.cfg.timeout_s else ""
        return f"console operator (asks on {via}{limit})"

    def question(self, hole: str) -> str:
        return self.cfg.prompt.replace("{hole}", hole)

    def secure(self, hole: str) -> bool:
        q = self.question(hole)
        handler = type(self)._handler
        answer = bool(handler(q)) if handler is not None else ask_stdin(q, self.cfg.timeout_s)
        self.answers.append((hole, answer))
        return answer


def build(spec: DeviceSpec, config: CellConfig, **_) -> ConsoleOperator:
    return ConsoleOperator(parse_options(ConsoleConfig, spec, config, "operator"))
