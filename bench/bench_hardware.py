"""Latencies of the real-device path: ur_rtde through cell/devices/ur.py against the fake UR controller.

    .venv/bin/python bench/bench_hardware.py [--repeats N]

Prints: connect time (driver process + four ur_rtde clients), one state read (pipe round trip to the driver
process and the client's newest RTDE package), an asynchronous moveL command (returns once the controller
acknowledged it), servoL calls per second, how long a protective stop takes to surface as a DeviceError
while a move is polled, how long connecting to a silent listener takes to fail (deadline 2 s), and disconnect.
All on loopback, fake streaming at 250 Hz; real controllers stream at 500 Hz over Ethernet.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import threading
import time

import numpy as np

from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from cell.devices.ur import URConfig, URRobot
from cell.errors import DeviceError, DeviceTimeout
from cell.sim.fake_ur.arm import HOME_Q
from cell.sim.fake_ur.control import start_fake


def ms(xs: list[float]) -> str:
    xs = sorted(x * 1000 for x in xs)
    return f"{statistics.median(xs):.2f} ms (min {xs[0]:.2f}, max {xs[-1]:.2f}, n={len(xs)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    fake = start_fake()
    rows: list[tuple[str, str]] = []
    try:
        with Progress(transient=True) as progress:
            task = progress.add_task("measuring", total=7)
            robot = URRobot(URConfig(type="ur", host=fake.host, command_timeout_s=3.0))
            connects = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                robot.connect()
                connects.append(time.perf_counter() - t0)
                if len(connects) < args.repeats:
                    robot._driver.kill()  # the next connect starts from scratch
            rows.append(("connect (driver process + receive/control/io/dashboard)", ms(connects)))
            progress.advance(task)

            reads = []
            for _ in range(500):
                t0 = time.perf_counter()
                robot._state(fresh=True)
                reads.append(time.perf_counter() - t0)
            rows.append(("state read (fresh; pose, q, force, safety, progress)", ms(reads)))
            progress.advance(task)

            cmds = []
            for i in range(args.repeats * 4):
                target = robot.tcp_pose()
                target[2] += 0.002 if i % 2 == 0 else -0.002
                t0 = time.perf_counter()
                robot.move_l(target, 0.25, 1.2)
                cmds.append(time.perf_counter() - t0)
                while not robot.motion_done():
                    time.sleep(0.002)
            rows.append(("moveL asynchronous: command acknowledged", ms(cmds)))
            progress.advance(task)

            pose = robot.tcp_pose()
            n, t0 = 0, time.perf_counter()
            t_next = t0
            while time.perf_counter() - t0 < 2.0:  # paced at 500 Hz, as a servo loop calls it
                pose = pose.copy()
                pose[1] += 2e-5
                robot.servo_l(pose, time=0.002, lookahead_time=0.05)
                n += 1
                t_next += 0.002
                time.sleep(max(0.0, t_next - time.perf_counter()))
            rate = n / (time.perf_counter() - t0)
            time.sleep(0.2)
            lag = float(np.linalg.norm(fake.state()["tcp_pose"][:3] - pose[:3]))
            rows.append(("servoL at a 500 Hz pace: achieved rate, error 0.2 s after the last target",
                         f"{rate:.0f} /s, {lag * 1000:.2f} mm"))
            robot.stop_l()
            while not robot.motion_done():
                time.sleep(0.002)
            progress.advance(task)

            detect = []
            for _ in range(args.repeats):
                target = robot.tcp_pose()
                target[0] -= 0.1
                robot.move_l(target, 0.05, 0.5)
                time.sleep(0.05)
                t0 = time.perf_counter()
                fake.fault("protective_stop")
                try:
                    while True:
                        robot.motion_done()
                        time.sleep(0.001)
                except DeviceError:
                    detect.append(time.perf_counter() - t0)
                robot.recover()
                fake.request("reset", q=list(HOME_Q))
            rows.append(("protective stop → DeviceError while polling a move", ms(detect)))
            progress.advance(task)

            t0 = time.perf_counter()
            robot.disconnect()
            rows.append(("disconnect (ur_rtde sleeps 500 ms per client)", f"{(time.perf_counter() - t0) * 1000:.0f} ms"))
            progress.advance(task)

            s = socket.socket()
            s.bind(("127.0.0.199", 30004))
            s.listen(4)
            held: list = []
            threading.Thread(target=lambda: [held.append(s.accept()[0]) for _ in range(4)], daemon=True).start()
            silent = URRobot(URConfig(type="ur", host="127.0.0.199", connect_timeout_s=2.0))
            t0 = time.perf_counter()
            try:
                silent.connect()
            except DeviceTimeout:
                pass
            rows.append(("connect to a silent listener fails (deadline 2 s)", f"{(time.perf_counter() - t0):.2f} s"))
            s.close()
            progress.advance(task)
    finally:
        fake.stop()
    table = Table(title="real-device path against the fake UR controller (loopback)")
    table.add_column("what")
    table.add_column("measured")
    for row in rows:
        table.add_row(*row)
    Console().print(table)


if __name__ == "__main__":
    main()
