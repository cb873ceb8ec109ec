"""Start a fake controller in its own process and drive its control port (for tests and benchmarks)."""

from __future__ import annotations

import json
import os
import random
import socket
import subprocess
import sys
import time

from cell.sim.fake_ur.server import CONTROL_PORT, DASHBOARD_PORT, GRIPPER_PORT, RTDE_PORT, SCRIPT_PORT


class FakeURProcess:
    """A running ``python -m cell.sim.fake_ur`` on one loopback address, with its control channel."""

    def __init__(self, host: str, proc: subprocess.Popen):
        self.host = host
        self.proc = proc
        self._sock: socket.socket | None = None
        self._file = None

    # --- control channel -----------------------------------------------------------------------
    def request(self, op: str, **args) -> dict:
        if self._sock is None:
            self._sock = socket.create_connection((self.host, CONTROL_PORT), timeout=5.0)
            self._file = self._sock.makefile("rb")
        self._sock.sendall((json.dumps({"op": op, **args}) + "\n").encode())
        reply = json.loads(self._file.readline())
        if not reply.pop("ok"):
            raise RuntimeError(f"fake UR control {op}: {reply.get('error')}")
        return reply

    def fault(self, name: str, **args) -> None:
        self.request("fault", name=name, **args)

    def clear(self) -> None:
        self.request("clear")

    def state(self) -> dict:
        return self.request("state")

    def stop(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _ports_free(host: str) -> bool:
    for port in (RTDE_PORT, SCRIPT_PORT, DASHBOARD_PORT, GRIPPER_PORT, CONTROL_PORT):
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            s.bind((host, port))
        except OSError:
            return False
        finally:
            s.close()
    return True


def start_fake(host: str | None = None, extra_args: list[str] | None = None, timeout: float = 20.0,
               rng: random.Random | None = None) -> FakeURProcess:
    """Start a fake on ``host`` or on a free loopback alias 127.0.0.N; wait until it is ready.

    N is drawn from 2..159: tests keep 160..254 for listeners of their own (silent ports, nothing listening)."""
    rng = rng or random.Random()
    tries = [host] if host else [f"127.0.0.{rng.randint(2, 159)}" for _ in range(20)]
    last = ""
    for h in tries:
        if host is None and not _ports_free(h):
            continue
        proc = subprocess.Popen([sys.executable, "-m", "cell.sim.fake_ur", "--host", h, *(extra_args or [])],
                                stdout=subprocess.PIPE, stderr=None, text=True,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
        t_end = time.monotonic() + timeout
        line = proc.stdout.readline() if proc.stdout else ""
        if line.strip() == "ready":
            return FakeURProcess(h, proc)
        proc.wait(max(0.1, t_end - time.monotonic()))
        last = f"fake UR on {h} exited with code {proc.returncode}"
    raise RuntimeError(last or "no free loopback address for a fake UR controller")
