"""The ur_rtde client in a process of its own: run as a script by `cell.devices.ur`, never imported there.

Why a process: ur_rtde's constructors block forever against a listener that accepts but never speaks
RTDE, and they hold the GIL while they do — a watchdog thread in the same process could never fire. Here
the parent waits on a pipe with a deadline and kills this process when it passes.

Protocol (multiprocessing.connection over an inherited socket, pickled tuples):
  child → ("stage", name) while connecting, then ("ready", info) or ("err", kind, message)
  parent → (op, args); child → ("ok", result) or ("err", kind, message); op "close" disconnects and exits.

Only the standard library and ur_rtde are imported, so a (re)connect starts in a fraction of a second.
stdout/stderr (ur_rtde prints its own diagnostics) go to a log file, never into the parent's terminal.
"""

import json
import os
import sys
from multiprocessing.connection import Connection


def _redirect_output(log_path: str) -> None:
    fd = os.open(log_path or os.devnull, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def main() -> int:
    conn = Connection(int(sys.argv[1]))
    host = sys.argv[2]
    opts = json.loads(sys.argv[3])
    _redirect_output(opts.get("log", ""))
    try:
        import dashboard_client
        import rtde_control
        import rtde_io
        import rtde_receive

        conn.send(("stage", "rtde_receive (port 30004)"))
        recv = rtde_receive.RTDEReceiveInterface(host, float(opts.get("frequency", -1.0)))
        conn.send(("stage", "rtde_control (ports 30004, 30003)"))
        flags = rtde_control.RTDEControlInterface.FLAG_UPLOAD_SCRIPT
        if opts.get("upper_range_registers"):
            flags |= rtde_control.RTDEControlInterface.FLAG_UPPER_RANGE_REGISTERS
        ctrl = rtde_control.RTDEControlInterface(host, float(opts.get("frequency", -1.0)), flags)
        conn.send(("stage", "rtde_io (port 30004)"))
        io = rtde_io.RTDEIOInterface(host, False, bool(opts.get("upper_range_registers", False)))
        conn.send(("stage", "dashboard (port 29999)"))
        dash = dashboard_client.DashboardClient(host)
        dash.connect(int(opts.get("dashboard_timeout_ms", 2000)))
    except Exception as e:  # the parent turns this into a one-line DeviceError
        conn.send(("err", "connect", f"{type(e).__name__}: {e}"))
        return 1

    def async_status():
        st = ctrl.getAsyncOperationProgressEx()
        return bool(st.isAsyncOperationRunning()), int(st.operationId())

    def state():
        return {
            "t": recv.getTimestamp(), "pose": list(recv.getActualTCPPose()), "q": list(recv.getActualQ()),
            "force": list(recv.getActualTCPForce()), "speed": list(recv.getActualTCPSpeed()),
            "safety_bits": int(recv.getSafetyStatusBits()), "safety_mode": int(recv.getSafetyMode()),
            "robot_mode": int(recv.getRobotMode()), "runtime": int(recv.getRuntimeState()),
            "din": int(recv.getActualDigitalInputBits()), "dout": int(recv.getActualDigitalOutputBits()),
            "connected": bool(recv.isConnected() and ctrl.isConnected()), "async": async_status(),
        }

    def info():
        return {"version": dash.polyscopeVersion(), "serial": dash.getSerialNumber(),
                "robot_mode": dash.robotmode(), "safety": dash.safetystatus(),
                "running": bool(ctrl.isProgramRunning())}

    def recover():
        dash.closeSafetyPopup()
        dash.unlockProtectiveStop()
        if "PROTECTIVE_STOP" in dash.safetystatus():
            return False
        return ctrl.reuploadScript() is not False

    ops = {
        "state": state,
        "info": info,
        "move_l": lambda p, v, a, asy: ctrl.moveL(p, v, a, asy),
        "move_j": lambda q, v, a, asy: ctrl.moveJ(q, v, a, asy),
        "speed_l": lambda tw, a, t: ctrl.speedL(tw, a, t),
        "servo_l": lambda p, v, a, t, la, g: ctrl.servoL(p, v, a, t, la, g),
        "stop_l": lambda a: ctrl.stopL(a) is not False,
        "speed_stop": lambda a: ctrl.speedStop(a) is not False,
        "servo_stop": lambda a: ctrl.servoStop(a) is not False,
        "zero_ft": lambda: ctrl.zeroFtSensor(),
        "set_tcp": lambda off: ctrl.setTcp(off),
        "set_payload": lambda m, cog: ctrl.setPayload(m, cog),
        "set_digital_out": lambda i, v: io.setStandardDigitalOut(i, v),
        "recover": recover,
    }
    def close_clients() -> None:
        for client in (ctrl, io, recv, dash):
            try:
                client.disconnect()
            except Exception:
                pass

    conn.send(("ready", {}))
    while True:
        try:
            op, args = conn.recv()
        except (EOFError, OSError):
            # the parent is gone (killed, crashed): do not leave a move running unattended
            try:
                ctrl.stopL(2.0)
            except Exception:
                pass
            close_clients()
            break
        if op == "close":
            close_clients()
            conn.send(("ok", None))
            break
        try:
            conn.send(("ok", ops[op](*args)))
        except Exception as e:
            conn.send(("err", type(e).__name__, str(e)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
