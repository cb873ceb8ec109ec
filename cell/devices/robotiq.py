"""A Robotiq 2F adaptive gripper through the URCap's socket (port 63352 of the robot controller).

Text protocol: ``GET VAR`` → ``VAR value``; ``SET VAR val [VAR val …]`` → ``ack``. Registers: ACT, GTO,
ATR, ARD, FOR, SPE, POS (0 open … 255 closed); read-only STA (3 = active), PRE (requested position echo),
OBJ (0 moving, 1/2 stopped on an object while opening/closing, 3 at the requested position), FLT (fault).
Activation: ACT 0 → STA 0 → ACT 1 → STA 3. A move: ``SET POS p SPE s FOR f GTO 1`` → PRE == p → OBJ ≠ 0.

Widths are metres (0 closed … stroke open, linear in POS), speeds m/s mapped onto SPE over the model's
speed range, forces N onto FOR. Every exchange has a deadline (``timeout_s``): a gripper that does not
answer fails with `DeviceTimeout`; a fault register ≠ 0 fails with `DeviceError` naming the fault.
"""

from __future__ import annotations

import socket
import threading
import time
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from cell.config import CellConfig, DeviceSpec
from cell.devices.base import Gripper
from cell.devices.options import is_placeholder, parse_options, where
from cell.errors import ConfigError, DeviceError, DeviceTimeout
from cell.safety import Limits

#: stroke (m), speed range (m/s) and force range (N) per model, from Robotiq's 2F-85/140 manual.
MODELS = {"2f-85": (0.085, 0.020, 0.150, 20.0, 235.0), "2f-140": (0.140, 0.030, 0.250, 10.0, 125.0)}

FAULTS = {
    0x05: "action delayed: the activation must complete before a new action",
    0x07: "the activation bit must be set before an action (activate the gripper)",
    0x08: "maximum operating temperature exceeded; let the gripper cool down",
    0x09: "no communication for at least 1 s",
    0x0A: "under the minimum operating voltage; check the tool power",
    0x0B: "automatic release in progress",
    0x0C: "internal fault; contact Robotiq support",
    0x0D: "activation fault: check that nothing blocks the fingers, then reactivate",
    0x0E: "overcurrent triggered; check for a blocked finger",
    0x0F: "automatic release completed",
}


class RobotiqConfig(BaseModel):
    """The ``gripper:`` entry of a cell config for ``type: robotiq``."""

    model_config = ConfigDict(extra="forbid")

    type: Literal["robotiq"]
    host: str | None = Field(None, description="defaults to the robot's controller (the URCap serves the socket)")
    port: int = Field(63352, ge=1, le=65535)
    model: Literal["2f-85", "2f-140"] = "2f-85"
    timeout_s: float = Field(2.0, gt=0, le=30, description="deadline for one request")
    activation_timeout_s: float = Field(5.0, gt=0, le=60)


class RobotiqGripper(Gripper):
    """`Gripper` over the Robotiq URCap socket (see the module docstring)."""

    def __init__(self, cfg: RobotiqConfig, host: str, limits: Limits | None = None, name: str = "gripper"):
        super().__init__(limits)
        self.cfg, self.host, self.name = cfg, host, name
        self.max_width, self.min_speed, self.max_speed, self.min_force, self.max_force = MODELS[cfg.model]
        self._sock: socket.socket | None = None
        self._buf = b""
        self._lock = threading.Lock()
        self._requested: int | None = None

    # --- lifecycle ----------------------------------------------------------------------------
    def connect(self) -> None:
        if self._sock is not None:
            return
        try:
            self._sock = socket.create_connection((self.host, self.cfg.port), timeout=self.cfg.timeout_s)
        except socket.timeout:
            raise DeviceTimeout(self.name, f"no answer from the Robotiq socket at {self.host}:{self.cfg.port} within "
                                f"{self.cfg.timeout_s:g} s; check that the Robotiq URCap is installed and running") from None
        except OSError as e:
            raise DeviceError(self.name, f"cannot connect to the Robotiq socket at {self.host}:{self.cfg.port} "
                              f"({e.strerror or e}); check the URCap and the address") from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf = b""
        self._get("STA")  # the socket answers: it is the gripper, not something else on the port

    def disconnect(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    @property
    def is_connected(self) -> bool:
        return self._sock is not None

    def status(self) -> str:
        sta, flt = self._get("STA"), self._get("FLT")
        state = {0: "reset (not activated)", 1: "activating", 3: "active"}.get(sta, f"STA {sta}")
        fault = "no fault" if flt == 0 else f"FAULT 0x{flt:02X}: {FAULTS.get(flt, 'unknown fault')}"
        return (f"Robotiq {self.cfg.model.upper()} at {self.host}:{self.cfg.port}: {state}, "
                f"width {self.width() * 1000:.1f} mm, {fault}")

    # --- protocol -----------------------------------------------------------------------------
    def _exchange(self, line: str, terminator: bytes) -> str:
        if self._sock is None:
            raise DeviceError(self.name, f"not connected to the Robotiq socket at {self.host}; connect first")
        with self._lock:
            try:
                self._sock.sendall(line.encode() + b"\n")
                t_end = time.monotonic() + self.cfg.timeout_s
                while terminator not in self._buf and not (terminator == b"ack" and self._buf.startswith(b"?")):
                    self._sock.settimeout(max(1e-3, t_end - time.monotonic()))
                    chunk = self._sock.recv(1024)
                    if not chunk:
                        raise ConnectionResetError("closed by the gripper")
                    self._buf += chunk
            except socket.timeout:
                self.disconnect()
                raise DeviceTimeout(self.name, f"the Robotiq gripper at {self.host} did not answer {line.split()[0]} "
                                    f"within {self.cfg.timeout_s:g} s; connection closed") from None
            except OSError as e:
                self.disconnect()
                raise DeviceError(self.name, f"lost the Robotiq socket at {self.host} ({e}); check the URCap, "
                                  "then reconnect") from None
            if self._buf.startswith(b"?"):
                self._buf = self._buf[1:].lstrip(b"\n")
                raise DeviceError(self.name, f"the gripper refused {line!r}")
            idx = self._buf.index(terminator) + len(terminator)
            reply, self._buf = self._buf[:idx], self._buf[idx:]
            return reply.decode("ascii", "replace").strip()

    def _get(self, var: str) -> int:
        reply = self._exchange(f"GET {var}", b"\n")
        parts = reply.split()
        if len(parts) != 2 or parts[0] != var or not parts[1].lstrip("-").isdigit():
            raise DeviceError(self.name, f"unexpected answer {reply!r} to GET {var}")
        return int(parts[1])

    def _set(self, **values: int) -> None:
        line = "SET " + " ".join(f"{k} {int(v)}" for k, v in values.items())
        if self._exchange(line, b"ack") != "ack":
            raise DeviceError(self.name, f"the gripper did not acknowledge {line!r}")

    def _check_fault(self) -> None:
        flt = self._get("FLT")
        if flt:
            raise DeviceError(self.name, f"Robotiq fault 0x{flt:02X}: {FAULTS.get(flt, 'unknown fault code')}")

    def _wait_for(self, var: str, value: int, timeout: float, what: str) -> None:
        t_end = time.monotonic() + timeout
        while self._get(var) != value:
            if time.monotonic() > t_end:
                self._check_fault()
                raise DeviceTimeout(self.name, f"{what} did not complete within {timeout:g} s")
            time.sleep(0.01)

    # --- Gripper ------------------------------------------------------------------------------
    def activate(self) -> None:
        """Reset and activate (the fingers open and close once on a real gripper); no-op when active."""
        if self._get("STA") == 3 and self._get("FLT") == 0:
            return
        self._set(ACT=0, GTO=0, ATR=0)
        self._wait_for("STA", 0, self.cfg.activation_timeout_s, "gripper reset")
        self._set(ACT=1)
        self._wait_for("STA", 3, self.cfg.activation_timeout_s, "gripper activation")
        self._check_fault()

    def _move(self, width: float, speed: float, force: float) -> None:
        width = min(width, self.max_width)
        pos = round(255 * (1.0 - width / self.max_width))
        spe = round(255 * min(1.0, max(0.0, (speed - self.min_speed) / (self.max_speed - self.min_speed))))
        frc = round(255 * min(1.0, max(0.0, (force - self.min_force) / (self.max_force - self.min_force))))
        self._set(POS=pos, SPE=spe, FOR=frc, GTO=1)
        self._check_fault()
        self._wait_for("PRE", pos, self.cfg.timeout_s, "gripper move request")
        self._requested = pos

    def width(self) -> float:
        return self.max_width * (1.0 - self._get("POS") / 255.0)

    def motion_done(self) -> bool:
        self._check_fault()
        return self._get("OBJ") != 0

    def object_detected(self) -> bool:
        return self._get("OBJ") in (1, 2)


def build(spec: DeviceSpec, config: CellConfig, robot=None, check: bool = False, **_) -> RobotiqGripper:
    """The ``gripper:`` entry → a connected, activated `RobotiqGripper` (host defaults to the robot's).

    ``check=True`` (`cell devices check`) connects without activating: activation moves the fingers."""
    cfg = parse_options(RobotiqConfig, spec, config, "gripper")
    host = cfg.host or getattr(getattr(robot, "cfg", None), "host", None)
    if is_placeholder(host):
        raise ConfigError(f"{where(config)}: robot.host: {host} is a placeholder; the gripper shares the robot's "
                          "address: set it (see docs/hardware.md)")
    if not host:
        raise ConfigError(f"{where(config)}: gripper.host: not set and the robot has no host to share; "
                          "set the controller's address")
    gripper = RobotiqGripper(cfg, host, config.limits)
    gripper.connect()
    if not check:
        gripper.activate()
    return gripper
