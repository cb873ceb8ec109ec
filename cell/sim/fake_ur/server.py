"""The fake UR controller's servers: RTDE (30004), script (30003), dashboard (29999), Robotiq (63352).

One `FakeUR` per loopback address (the client hard-codes the ports; only the host can change). It runs in
its own process (`python -m cell.sim.fake_ur --host 127.0.0.N`): the ur_rtde constructors hold the GIL,
so a fake served from threads of the client's process would deadlock.

A fifth port, `CONTROL_PORT`, is the test harness's handle: JSON lines to inject faults, place an object
between the fingers, push on the wrist, read the true state. Faults:

- ``protective_stop`` / ``estop``: the arm halts, the safety bits and modes say so, the program stops.
- ``stop_script``: the control script stops (runtime state STOPPED), as a Stop on the pendant does.
- ``halt``: the arm stops mid-move and reports the move finished, with no fault bits (a lost move).
- ``drop``: every connection is closed and nothing listens until ``clear``.
- ``silent``: connections are accepted and held, nothing is sent (streams stop too).
- ``slow``: every reply and data package waits ``seconds`` first.
- ``gripper_fault`` (a Robotiq FLT code) / ``gripper_silent``.
"""

from __future__ import annotations

import json
import socket
import struct
import sys
import threading
import time

import numpy as np

from cell.sim.fake_ur import rtde_wire as w
from cell.sim.fake_ur.arm import HOME_Q, REALTIME, Arm, Script
from cell.sim.fake_ur.gripper import RobotiqModel

RTDE_PORT, SCRIPT_PORT, DASHBOARD_PORT, GRIPPER_PORT = 30004, 30003, 29999, 63352
CONTROL_PORT = 30100
CONTROLLER_VERSION = (5, 11, 6, 108949)  # a 5.11-series e-Series controller: the client's safest path
SERIAL = "20205500001"


class _Conn:
    """An accepted socket with a send lock (replies and the data stream write from two threads)."""

    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.lock = threading.Lock()
        self.open = True

    def send(self, data: bytes) -> bool:
        try:
            with self.lock:
                self.sock.sendall(data)
            return True
        except OSError:
            self.open = False
            return False

    def close(self) -> None:
        self.open = False
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


def _recv_exact(sock: socket.socket, n: int) -> bytes | None:
    buf = b""
    while len(buf) < n:
        try:
            chunk = sock.recv(n - len(buf))
        except OSError:
            return None
        if not chunk:
            return None
        buf += chunk
    return buf


class FakeUR:
    def __init__(self, host: str, rate_hz: float = 250.0, q0=HOME_Q, contact_z: float | None = None,
                 activation_time: float = 0.2, log=None):
        if not host.startswith("127."):
            raise ValueError(f"the fake UR controller serves loopback addresses only (127.0.0.N), got {host!r}")
        self.host = host
        self.rate_hz = rate_hz
        self.arm = Arm(q0, contact_z=contact_z)
        self.script = Script(self.arm)
        self.gripper = RobotiqModel(activation_time)
        self.inputs: dict[str, float | int] = {}
        self.silent = False
        self.slow = 0.0
        self.dropped = False
        self.gripper_silent = False
        self.conns: set[_Conn] = set()
        self.conns_lock = threading.Lock()
        self.listeners: dict[int, socket.socket] = {}
        self.stopping = threading.Event()
        self.log = log or (lambda msg: print(f"fake-ur {host}: {msg}", file=sys.stderr, flush=True))
        self._snap: tuple[float, dict] = (0.0, {})
        self._snap_lock = threading.Lock()
        self.handlers = {RTDE_PORT: self._rtde, SCRIPT_PORT: self._script_upload,
                         DASHBOARD_PORT: self._dashboard, GRIPPER_PORT: self._robotiq}

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self) -> None:
        """Bind every port (OSError when one is taken) and serve in background threads."""
        ctl = self._bind(CONTROL_PORT)
        threading.Thread(target=self._accept_loop, args=(ctl, self._control, True), daemon=True).start()
        self._listen_all()

    def _bind(self, port: int) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((self.host, port))
        except OSError:
            s.close()
            raise
        s.listen(8)
        s.settimeout(0.1)
        return s

    def _listen_all(self) -> None:
        bound = []
        try:
            for port in self.handlers:
                for attempt in range(20):  # a listener closed a moment ago may take a few ms to let go
                    try:
                        bound.append((port, self._bind(port)))
                        break
                    except OSError:
                        if attempt == 19:
                            raise
                        time.sleep(0.05)
        except OSError:
            for _, s in bound:
                s.close()
            raise
        for port, s in bound:
            self.listeners[port] = s
            threading.Thread(target=self._accept_loop, args=(s, self.handlers[port], False), daemon=True).start()

    def stop(self) -> None:
        self.stopping.set()
        self._close_all()

    def _close_all(self) -> None:
        for s in list(self.listeners.values()):
            try:
                s.shutdown(socket.SHUT_RDWR)  # stops listening now, even while a thread sits in accept()
            except OSError:
                pass
            s.close()
        self.listeners.clear()
        with self.conns_lock:
            conns = list(self.conns)
            self.conns.clear()
        for c in conns:
            c.close()

    def _accept_loop(self, lsock: socket.socket, handler, is_control: bool) -> None:
        while not self.stopping.is_set():
            try:
                sock, _ = lsock.accept()
            except socket.timeout:
                continue
            except OSError:
                return  # closed (drop or stop)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(None)
            conn = _Conn(sock)
            if not is_control:
                with self.conns_lock:
                    self.conns.add(conn)
            threading.Thread(target=self._serve, args=(conn, handler, is_control), daemon=True).start()

    def _serve(self, conn: _Conn, handler, is_control: bool) -> None:
        try:
            handler(conn)
        except Exception as e:  # a broken client must not take the fake down
            if conn.open and not self.stopping.is_set():
                self.log(f"{handler.__name__}: {type(e).__name__}: {e}")
        finally:
            conn.close()
            with self.conns_lock:
                self.conns.discard(conn)

    def _hold_while_silent(self, conn: _Conn) -> bool:
        """Block while the fake is silent; False when the connection went away meanwhile."""
        while self.silent and conn.open and not self.stopping.is_set():
            time.sleep(0.02)
        if self.slow > 0:
            time.sleep(self.slow)
        return conn.open

    # --- RTDE -----------------------------------------------------------------------------------
    def _snapshot(self) -> dict:
        """The controller's outputs, recomputed at most once per stream period (shared by connections)."""
        with self._snap_lock:
            t, snap = self._snap
            now = time.monotonic()
            if now - t >= 0.5 / self.rate_hz:
                snap = self.arm.outputs(self.script.registers())
                self._snap = (now, snap)
            return snap

    def _rtde(self, conn: _Conn) -> None:
        sock = conn.sock
        outputs: list[tuple[int, list[str], list[str], struct.Struct]] = []
        inputs: dict[int, tuple[list[str], list[str], struct.Struct]] = {}
        streaming = threading.Event()
        freq = [125.0]
        while conn.open:
            head = _recv_exact(sock, 3)
            if head is None:
                break
            size, cmd = w.HEADER.unpack(head)
            payload = _recv_exact(sock, size - 3) if size > 3 else b""
            if payload is None:
                break
            if cmd == w.DATA_PACKAGE:
                self._rtde_input(payload, inputs)
                continue
            if not self._hold_while_silent(conn):
                break
            if cmd == w.REQUEST_PROTOCOL_VERSION:
                conn.send(w.message(cmd, b"\x01"))
            elif cmd == w.GET_URCONTROL_VERSION:
                conn.send(w.message(cmd, struct.pack(">IIII", *CONTROLLER_VERSION)))
            elif cmd == w.SETUP_OUTPUTS:
                freq[0] = struct.unpack(">d", payload[:8])[0]
                names = w.parse_names(payload[8:])
                types = [w.output_type(n) for n in names]
                missing = [n for n, t in zip(names, types) if t is None]
                rid = len(outputs) + 1
                if missing:
                    self.log(f"RTDE outputs not found: {', '.join(missing)}")
                    conn.send(w.message(cmd, bytes([0]) + ",".join(t or "NOT_FOUND" for t in types).encode()))
                    continue
                outputs.append((rid, names, types, w.recipe_format(types)))
                conn.send(w.message(cmd, bytes([rid]) + ",".join(types).encode()))
            elif cmd == w.SETUP_INPUTS:
                names = w.parse_names(payload)
                types = [w.input_type(n) for n in names]
                rid = len(inputs) + 1
                if any(t is None for t in types):
                    self.log(f"RTDE inputs not found: {', '.join(n for n, t in zip(names, types) if t is None)}")
                    conn.send(w.message(cmd, bytes([0]) + ",".join(t or "NOT_FOUND" for t in types).encode()))
                    continue
                if names and names[0] == "input_int_register_24":
                    self.script.offset = 24
                inputs[rid] = (names, types, w.recipe_format(types))
                conn.send(w.message(cmd, bytes([rid]) + ",".join(types).encode()))
            elif cmd == w.START:
                conn.send(w.message(cmd, b"\x01"))
                if outputs and not streaming.is_set():
                    streaming.set()
                    threading.Thread(target=self._stream, args=(conn, outputs[-1], freq[0], streaming),
                                     daemon=True).start()
            elif cmd == w.PAUSE:
                streaming.clear()
                conn.send(w.message(cmd, b"\x01"))
            else:
                self.log(f"RTDE: unknown command {cmd}")
        streaming.clear()

    def _rtde_input(self, payload: bytes, inputs) -> None:
        rid = payload[0]
        if rid not in inputs:
            self.log(f"RTDE: data package for unknown input recipe {rid}")
            return
        names, types, fmt = inputs[rid]
        values = w.unpack_values(fmt, types, payload)
        got = dict(zip(names, values))
        with self.arm.lock:
            self.inputs.update(got)
            if "standard_digital_output_mask" in got:
                mask, val = got["standard_digital_output_mask"], got.get("standard_digital_output", 0)
                self.arm.digital_out = (self.arm.digital_out & ~mask) | (val & mask)
            cmd_key = f"input_int_register_{self.script.offset}"
            if cmd_key in got:
                self.script.handle(self.inputs)
                if int(got[cmd_key]) not in REALTIME:
                    self._snap = (0.0, {})  # the handshake: the next package shows the command's effect

    def _stream(self, conn: _Conn, recipe, freq: float, streaming: threading.Event) -> None:
        rid, names, types, fmt = recipe
        period = 1.0 / min(max(freq, 1.0), self.rate_hz)
        zero = {t: (0.0,) * 3 if t == "VECTOR3D" else (0,) * 6 if "INT" in t and "VECTOR" in t
                else (0.0,) * 6 if t == "VECTOR6D" else 0 for t in set(types)}
        t_next = time.monotonic()
        while streaming.is_set() and conn.open and not self.stopping.is_set():
            if not self.silent:
                snap = self._snapshot()
                values = [snap.get(n, zero[t]) for n, t in zip(names, types)]
                if not conn.send(w.message(w.DATA_PACKAGE, w.pack_values(fmt, rid, types, values))):
                    break
            t_next += max(period, self.slow)
            delay = t_next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                t_next = time.monotonic()

    # --- script upload (30003) ------------------------------------------------------------------
    def _script_upload(self, conn: _Conn) -> None:
        sock = conn.sock
        buf = b""
        sock.settimeout(0.05)
        while conn.open and not self.stopping.is_set():
            try:
                chunk = sock.recv(65536)
                if not chunk:
                    break
                buf += chunk
                continue
            except socket.timeout:
                pass
            except OSError:
                break
            if buf:
                self._run_script(buf.decode("utf-8", "replace"))
                buf = b""
        if buf:
            self._run_script(buf.decode("utf-8", "replace"))

    def _run_script(self, text: str) -> None:
        first = text.lstrip().splitlines()[0] if text.strip() else ""
        if not first.startswith("def ") or text.rstrip().splitlines()[-1].strip() != "end":
            self.log(f"script ignored (not a complete program): {first[:40]!r}")
            return
        with self.arm.lock:
            self.arm.update(force=True)
            self.arm.halt()
            self.script.reset()
            if not self.arm.start_program():
                self.log("script upload refused: a protective or emergency stop is active")

    # --- dashboard (29999) ---------------------------------------------------------------------
    def _dashboard(self, conn: _Conn) -> None:
        if not self._hold_while_silent(conn):
            return
        conn.send(b"Connected: Universal Robots Dashboard Server\n")
        f = conn.sock.makefile("rb")
        for raw in f:
            line = raw.decode("utf-8", "replace").strip()
            if not self._hold_while_silent(conn):
                return
            reply = self._dashboard_reply(line)
            conn.send((reply + "\n").encode())
            if line == "quit":
                return

    def _dashboard_reply(self, line: str) -> str:
        arm = self.arm
        low = line.lower()
        with arm.lock:
            running = arm.runtime_state == 2
            if low == "polyscopeversion":
                return "URSoftware {}.{}.{}.{} (Mar 17 2022)".format(*CONTROLLER_VERSION)
            if low == "get serial number":
                return SERIAL
            if low == "get robot model":
                return "UR5"
            if low == "is in remote control":
                return "true"
            if low == "running":
                return f"Program running: {'true' if running else 'false'}"
            if low == "programstate":
                return f"{'PLAYING' if running else 'STOPPED'} rtde_control"
            if low == "stop":
                arm.stop_program()
                return "Stopped"
            if low == "play":
                return "Starting program" if arm.start_program() else "Failed to execute: play"
            if low == "pause":
                return "Pausing program"
            if low.startswith("load "):
                return f"Loading program: {line[5:]}"
            if low == "get loaded program":
                return "Loaded program: <unnamed>"
            if low == "robotmode":
                names = {3: "POWER_OFF", 5: "IDLE", 7: "RUNNING"}
                return f"Robotmode: {names.get(arm.robot_mode(), 'RUNNING')}"
            if low in ("safetystatus", "safetymode"):
                names = {1: "NORMAL", 3: "PROTECTIVE_STOP", 7: "ROBOT_EMERGENCY_STOP"}
                return f"{'Safetystatus' if low == 'safetystatus' else 'Safetymode'}: {names[arm.safety_mode()]}"
            if low == "unlock protective stop":
                if arm.protective_stop:
                    arm.protective_stop = False
                    return "Protective stop releasing"
                return "Cannot unlock protective stop until 5s after occurrence. Always inspect cause of protective stop before unlocking"
            if low == "close safety popup":
                return "closing safety popup"
            if low == "close popup":
                return "closing popup"
            if low == "power on":
                arm.powered = True
                return "Powering on"
            if low == "power off":
                arm.powered = False
                return "Powering off"
            if low == "brake release":
                return "Brake releasing"
            if low == "restart safety":
                arm.clear_faults()
                return "Restarting safety"
            if low == "isprogramsaved":
                return "true rtde_control"
            if low == "quit":
                return "Disconnected"
        return f"could not understand: '{line}'"

    # --- Robotiq (63352) -------------------------------------------------------------------------
    def _robotiq(self, conn: _Conn) -> None:
        f = conn.sock.makefile("rb")
        for raw in f:
            line = raw.decode("ascii", "replace").strip()
            while self.gripper_silent and conn.open:
                time.sleep(0.02)
            if self.slow > 0:
                time.sleep(self.slow)
            parts = line.split()
            if len(parts) == 2 and parts[0] == "GET":
                value = self.gripper.get(parts[1])
                conn.send(f"{parts[1]} {value if value is not None else '?'}\n".encode())
            elif len(parts) >= 3 and parts[0] == "SET" and len(parts) % 2 == 1:
                try:
                    pairs = [(parts[i], int(parts[i + 1])) for i in range(1, len(parts), 2)]
                except ValueError:
                    conn.send(b"?")
                    continue
                conn.send(b"ack" if self.gripper.set(pairs) else b"?")
            else:
                conn.send(b"?")

    # --- control (test harness) ----------------------------------------------------------------
    def _control(self, conn: _Conn) -> None:
        f = conn.sock.makefile("rb")
        for raw in f:
            try:
                req = json.loads(raw)
                reply = {"ok": True, **(self.control(req) or {})}
            except Exception as e:
                reply = {"ok": False, "error": f"{type(e).__name__}: {e}"}
            conn.send((json.dumps(reply) + "\n").encode())

    def control(self, req: dict) -> dict | None:
        op = req.get("op")
        arm = self.arm
        if op == "ping":
            return {}
        if op == "fault":
            name = req["name"]
            if name == "protective_stop":
                arm.trigger_protective_stop("protective stop (injected)")
            elif name == "estop":
                arm.trigger_estop()
            elif name == "stop_script":
                arm.stop_program()
            elif name == "halt":  # the arm stops, and nothing says why (a controller that lost a move)
                with arm.lock:
                    arm.update(force=True)
                    arm.halt()
            elif name == "silent":
                self.silent = True
            elif name == "slow":
                self.slow = float(req.get("seconds", 1.0))
            elif name == "drop":
                self.dropped = True
                self._close_all()
            elif name == "gripper_fault":
                self.gripper.fault(int(req.get("code", 0x0E)))
            elif name == "gripper_silent":
                self.gripper_silent = True
            else:
                raise ValueError(f"unknown fault {name!r}")
            self._snap = (0.0, {})
            return {}
        if op == "clear":
            self.silent, self.slow, self.gripper_silent = False, 0.0, False
            arm.clear_faults()
            self.gripper.fault(0)
            if self.dropped:
                self.dropped = False
                self._listen_all()
            self._snap = (0.0, {})
            return {}
        if op == "reset":
            with arm.lock:
                arm.update(force=True)
                arm.halt()
                arm.q = np.asarray(req.get("q", HOME_Q), dtype=float)
                arm.external_wrench = np.zeros(6)
                arm.ft_offset = np.zeros(6)
                arm.tcp_offset = np.zeros(6)
            self._snap = (0.0, {})
            return {}
        if op == "object":
            self.gripper.set_object(req.get("width"))
            return {}
        if op == "wrench":
            with arm.lock:
                arm.external_wrench = np.asarray(req["wrench"], dtype=float)
            return {}
        if op == "contact":
            with arm.lock:
                arm.contact_z = req.get("z")
                arm.contact_stiffness = float(req.get("stiffness", arm.contact_stiffness))
            return {}
        if op == "digital_in":
            with arm.lock:
                arm.digital_in = int(req["bits"])
            return {}
        if op == "state":
            with arm.lock:
                arm.update(force=True)
                return {"q": arm.q.tolist(), "tcp_pose": arm.tcp_pose().tolist(),
                        "tcp_force": arm.tcp_force().tolist(), "tcp_offset": arm.tcp_offset.tolist(),
                        "runtime_state": arm.runtime_state, "protective_stop": arm.protective_stop,
                        "estop": arm.estop, "moving": arm.moving, "digital_out": arm.digital_out,
                        "gripper_width": self.gripper.width(), "gripper_pos": self.gripper.get("POS"),
                        "gripper_sta": self.gripper.get("STA"), "log": self.script.log[-20:],
                        "connections": len(self.conns)}
        raise ValueError(f"unknown op {op!r}")
