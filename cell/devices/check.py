"""`cell devices check`: connect to every device of a cell config, one status line each, never hanging.

Each device is built by its module (`build(spec, config, check=True, …)`: connect, no motion — a Robotiq
gripper is not activated) in a worker thread that gets a deadline: the device's own deadlines (ur_rtde in
a driver process, socket timeouts) should end it first; the thread deadline is the guard for anything
that still blocks. A device that fails or runs late is reported and the check goes on to the next one.
A simulated cell is opened as a whole and each of its devices reports its status.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace

from cell.config import CellConfig
from cell.devices import _module, open_cell
from cell.errors import CellError

DEFAULT_DEADLINE_S = 15.0


@dataclass
class DeviceCheck:
    key: str  # robot, gripper, cameras.<name>, operator
    ok: bool
    line: str  # status line, or the one-line reason it failed
    seconds: float


def _run_with_deadline(fn: Callable[[], str], deadline: float) -> tuple[bool, str]:
    result: dict = {}

    def work():
        try:
            result["line"] = fn()
        except CellError as e:
            result["error"] = str(e).replace("\n", "; ")
        except Exception as e:  # an SDK's own exception: still one line
            result["error"] = f"{type(e).__name__}: {' '.join(str(e).split())[:200]}"

    t = threading.Thread(target=work, daemon=True)
    t.start()
    t.join(deadline)
    if t.is_alive():
        return False, f"no answer within {deadline:g} s (gave up; check the device and its address)"
    if "error" in result:
        return False, result["error"]
    return True, result["line"]


def _deadline_for(spec, default: float) -> float:
    opts = spec.options()
    inner = max(float(opts.get(k, 0.0) or 0.0) for k in ("connect_timeout_s", "timeout_s", "activation_timeout_s")) \
        if opts else 0.0
    return max(default, inner + 5.0)


def check_devices(config: CellConfig, deadline_s: float = DEFAULT_DEADLINE_S,
                  on_result: Callable[[DeviceCheck], None] | None = None) -> list[DeviceCheck]:
    """Check every device of ``config``; results in order robot, gripper, cameras, operator."""
    results: list[DeviceCheck] = []

    def report(key: str, ok: bool, line: str, t0: float) -> None:
        r = DeviceCheck(key, ok, line, time.monotonic() - t0)
        results.append(r)
        if on_result:
            on_result(r)

    if config.is_sim:
        t0 = time.monotonic()
        opened: dict = {}

        def open_sim() -> str:
            opened["cell"] = open_cell(config)
            return "opened"

        ok, line = _run_with_deadline(open_sim, deadline_s)
        if not ok:
            report("cell", False, line, t0)
            return results
        cell = opened["cell"]
        try:
            for key, dev in [("robot", cell.robot), ("gripper", cell.gripper),
                             *[(f"cameras.{n}", c) for n, c in cell.cameras.items()]]:
                t0 = time.monotonic()
                report(key, *_run_with_deadline(dev.status, deadline_s), t0)
        finally:
            cell.close()
        return results

    devices: dict[str, object] = {}

    def build(key: str, spec, **kw) -> Callable[[], str]:
        def fn() -> str:
            dev = _module(spec, key, config).build(spec, config, check=True, **kw)
            devices[key] = dev
            status = getattr(dev, "status", None)
            return status() if callable(status) else type(dev).__name__
        return fn

    t0 = time.monotonic()
    report("robot", *_run_with_deadline(build("robot", config.robot), _deadline_for(config.robot, deadline_s)), t0)
    robot = devices.get("robot") or SimpleNamespace(cfg=SimpleNamespace(host=config.robot.options().get("host")))
    t0 = time.monotonic()
    report("gripper", *_run_with_deadline(build("gripper", config.gripper, robot=robot),
                                          _deadline_for(config.gripper, deadline_s)), t0)
    for name, spec in config.cameras.items():
        t0 = time.monotonic()
        key = f"cameras.{name}"
        report(key, *_run_with_deadline(build(key, spec, name=name, robot=devices.get("robot")),
                                        _deadline_for(spec, deadline_s)), t0)
    t0 = time.monotonic()
    report("operator", *_run_with_deadline(build("operator", config.operator), deadline_s), t0)
    for dev in devices.values():
        try:
            if getattr(dev, "is_connected", False):
                dev.disconnect()
        except Exception:
            pass
    return results
