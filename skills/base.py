"""The skill contract: a py_trees Behaviour that reports one attempt record per execution.

A skill subclasses `Skill`, declares a pydantic ``Params`` model and the failure causes it can report, and
writes its work as a generator in ``run()``: each ``yield`` hands control back to the tree until the next
tick, so ``update()`` never blocks while the code still reads top to bottom::

    @register("move_to")
    class MoveTo(Skill):
        '''Move the TCP linearly to a named pose of the cell config.'''
        class Params(BaseModel):
            pose: str
            speed: float = 0.25
        causes = ("unreachable", "timeout")

        def run(self):
            self.cell.robot.move_l(self.cell.pose(self.params.pose), self.params.speed)
            yield from self.wait_until(self.cell.robot.motion_done, timeout=20.0)

``run`` returning (or reaching its end) is SUCCESS; ``self.fail(cause, message)`` ends it with FAILURE and
the cause; a `CellError` raised inside is turned into FAILURE with a mapped cause (nothing raises through
the tree, except an e-stop, which the runner handles tree-wide). When the tree interrupts the skill
(a timeout, a halt), ``halt()`` stops whatever the skill started — by default the robot.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np
import py_trees
from pydantic import BaseModel
from py_trees.common import Status

from cell.errors import CellError, DeviceError, EmergencyStop, SafetyError, UnreachableError

#: Causes every skill may report in addition to its own.
COMMON_CAUSES = ("timeout", "unreachable", "safety_limit", "device_fault", "interrupted", "internal_error")


@dataclass
class AttemptRecord:
    """One execution of one skill: what was asked, what happened, what was measured."""

    skill: str
    node_path: str
    params: dict[str, Any]
    started: float  # cell-clock seconds
    wall_started: float  # time.time()
    ended: float | None = None
    outcome: str | None = None  # "success" | "failure" | "interrupted"
    cause: str | None = None
    message: str = ""
    measurements: dict[str, Any] = field(default_factory=dict)
    artifacts: list[tuple[str, str]] = field(default_factory=list)  # (kind, path)


class AttemptSink(Protocol):
    """Where skills send their records and artifacts (the run recorder of `cell.runner`)."""

    def artifact_path(self, record: AttemptRecord, filename: str) -> Path: ...

    def attempt_finished(self, record: AttemptRecord) -> None: ...


class _NullSink:
    """Used when a tree is ticked without a runner: artifacts go to a temporary folder, made when the first one
    is asked for (every skill starts with one of these until a runner sets its own: made up front, each skill
    built left an empty folder behind) and removed when the process exits — a run's artifacts are kept by its
    runner; these are a test's or a bench's, and a test run left ≈ 100 folders of overlays in /tmp."""

    def __init__(self) -> None:
        self._dir: Path | None = None
        self.records: list[AttemptRecord] = []

    @property
    def dir(self) -> Path:
        if self._dir is None:
            import atexit
            import shutil
            import tempfile

            self._dir = Path(tempfile.mkdtemp(prefix="harnesscell-"))
            atexit.register(shutil.rmtree, self._dir, True)
        return self._dir

    def artifact_path(self, record: AttemptRecord, filename: str) -> Path:
        return self.dir / f"{len(self.records)}-{filename}"

    def attempt_finished(self, record: AttemptRecord) -> None:
        self.records.append(record)


class SkillFailure(Exception):
    """Raised by `Skill.fail` to end ``run`` with FAILURE and a cause."""

    def __init__(self, cause: str, message: str = ""):
        self.cause, self.message = cause, message
        super().__init__(f"{cause}: {message}")


def node_path(behaviour: py_trees.behaviour.Behaviour) -> str:
    """'root/child/grandchild' names from the root down to ``behaviour``."""
    names = []
    node = behaviour
    while node is not None:
        names.append(node.name)
        node = node.parent
    return "/".join(reversed(names))


class Skill(py_trees.behaviour.Behaviour):
    """Base of every skill. Subclasses set ``Params``, ``causes`` and implement ``run``."""

    skill_name: ClassVar[str] = ""  # set by `skills.registry.register`
    Params: ClassVar[type[BaseModel]]
    causes: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: BaseModel | dict | None = None, name: str | None = None):
        super().__init__(name=name or self.skill_name or type(self).__name__)
        if params is None:
            params = {}
        self.params = params if isinstance(params, BaseModel) else self.Params.model_validate(params)
        self.cell = None
        self.sink: AttemptSink = _NullSink()
        self.record: AttemptRecord | None = None
        self.feedback_message = ""
        self._gen: Generator | None = None

    # --- lifecycle (py_trees) ------------------------------------------------------------------
    def setup(self, **kwargs: Any) -> None:
        """Receive the open cell (``cell=``) and the attempt sink (``sink=``); no motion here."""
        self.cell = kwargs.get("cell", self.cell)
        if kwargs.get("sink") is not None:
            self.sink = kwargs["sink"]

    def initialise(self) -> None:
        if self.cell is None:
            raise RuntimeError(f"skill {self.name!r} ticked before setup(cell=...)")
        self.record = AttemptRecord(skill=self.skill_name, node_path=node_path(self),
                                    params=self.params.model_dump(mode="json"), started=self.cell.clock.now(),
                                    wall_started=time.time())
        self.feedback_message = ""
        self._gen = self.run()

    def update(self) -> Status:
        assert self._gen is not None
        try:
            next(self._gen)
            return Status.RUNNING
        except StopIteration as stop:
            return self._finish(Status.SUCCESS if stop.value in (None, True, Status.SUCCESS) else Status.FAILURE,
                                None if stop.value in (None, True, Status.SUCCESS) else "internal_error",
                                "" if stop.value in (None, True, Status.SUCCESS) else f"run() returned {stop.value!r}")
        except SkillFailure as f:
            return self._finish(Status.FAILURE, f.cause, f.message)
        except EmergencyStop:
            raise
        except UnreachableError as e:
            return self._finish(Status.FAILURE, "unreachable", str(e))
        except SafetyError as e:
            return self._finish(Status.FAILURE, "safety_limit", str(e))
        except DeviceError as e:
            self.device_fault = e
            return self._finish(Status.FAILURE, "device_fault", str(e))
        except CellError as e:
            return self._finish(Status.FAILURE, "internal_error", str(e))
        except Exception as e:  # a bug in a skill must not take the run down; it is logged with its trace
            tb = traceback.format_exc(limit=6)
            return self._finish(Status.FAILURE, "internal_error", f"{type(e).__name__}: {e}\n{tb}")

    def terminate(self, new_status: Status) -> None:
        if self.record is None:
            return
        if new_status == Status.INVALID and self.record.outcome is None:
            # interrupted by a parent (timeout, halt, stop): stop what this skill started
            if self._gen is not None:
                self._gen.close()
            try:
                self.halt()
            finally:
                self._close_record("interrupted", "interrupted", "halted by the tree")
        self._gen = None

    # --- for subclasses -------------------------------------------------------------------------
    def run(self) -> Generator[None, None, Any]:
        """The skill's work; ``yield`` to wait a tick. Override."""
        raise NotImplementedError(f"skill {self.skill_name!r} has no run()")
        yield  # pragma: no cover

    def halt(self) -> None:
        """Stop what ``run`` started when interrupted. Default: stop the robot."""
        if self.cell is not None:
            self.cell.robot.stop_l()

    def fail(self, cause: str, message: str = "") -> None:
        """End the attempt with FAILURE and ``cause`` (one of ``causes`` or COMMON_CAUSES)."""
        if cause not in self.causes and cause not in COMMON_CAUSES:
            raise ValueError(f"skill {self.skill_name!r} reports unknown cause {cause!r}; declare it in causes")
        raise SkillFailure(cause, message)

    def measure(self, **values: Any) -> None:
        """Record measurements (numbers, lists, short strings; arrays are converted to lists)."""
        assert self.record is not None
        for k, v in values.items():
            self.record.measurements[k] = _jsonable(v)

    def feedback(self, message: str) -> None:
        """One line of progress for the UI and the event log."""
        self.feedback_message = message

    def save_artifact(self, kind: str, filename: str, write: Callable[[Path], None]) -> Path:
        """Write an artifact through ``write(path)`` and attach it to this attempt."""
        assert self.record is not None
        path = self.sink.artifact_path(self.record, filename)
        path.parent.mkdir(parents=True, exist_ok=True)
        write(path)
        self.record.artifacts.append((kind, str(path)))
        return path

    def save_image(self, kind: str, filename: str, rgb: np.ndarray) -> Path:
        """Save an RGB (or single-channel) uint8 image as PNG and attach it."""
        import cv2

        img = rgb if rgb.ndim == 2 else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        return self.save_artifact(kind, filename, lambda p: cv2.imwrite(str(p), img))

    def wait_until(self, condition: Callable[[], bool], timeout: float, cause: str = "timeout",
                   what: str = "") -> Generator[None, None, None]:
        """Yield ticks until ``condition()`` is true; FAILURE with ``cause`` after ``timeout`` cell seconds."""
        t_end = self.cell.clock.now() + timeout
        while not condition():
            if self.cell.clock.now() > t_end:
                self.fail(cause, what or f"not done within {timeout:g} s")
            yield

    def wait_seconds(self, seconds: float) -> Generator[None, None, None]:
        """Yield ticks for ``seconds`` of cell time."""
        t_end = self.cell.clock.now() + seconds
        while self.cell.clock.now() < t_end:
            yield

    def move_and_wait(self, pose, speed: float = 0.1, accel: float = 0.5, timeout: float = 30.0):
        """Start a linear move and yield until it is done (``yield from self.move_and_wait(p)``)."""
        self.cell.robot.move_l(pose, speed, accel, asynchronous=True)
        yield
        yield from self.wait_until(self.cell.robot.motion_done, timeout, what="robot move did not finish")

    # --- internals ------------------------------------------------------------------------------
    def _finish(self, status: Status, cause: str | None, message: str) -> Status:
        self._close_record("success" if status == Status.SUCCESS else "failure", cause, message)
        if message:
            self.feedback_message = message.splitlines()[0]
        return status

    def _close_record(self, outcome: str, cause: str | None, message: str) -> None:
        rec = self.record
        if rec is None or rec.outcome is not None:
            return
        rec.ended = self.cell.clock.now()
        rec.outcome, rec.cause, rec.message = outcome, cause, message
        self.sink.attempt_finished(rec)


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return v
