"""``python -m cell.sim.fake_ur --host 127.0.0.N``: serve a fake UR5e controller + Robotiq gripper.

Prints one ``ready`` line on stdout once every port listens, then serves until SIGINT/SIGTERM.
Exit code 2 when a port is taken (another fake, or a real service, on that address).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading



def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cell.sim.fake_ur", description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.2", help="loopback address to serve on (127.0.0.N)")
    ap.add_argument("--rate", type=float, default=250.0, help="RTDE stream rate cap in Hz (default 250)")
    ap.add_argument("--contact-z", type=float, default=None,
                    help="z (m, base frame) of a stiff plane the TCP pushes on (F/T reads the contact)")
    ap.add_argument("--object-width", type=float, default=None,
                    help="width (m) of an object between the gripper fingers (closing stops on it)")
    ap.add_argument("--activation-time", type=float, default=0.2, help="gripper activation time (s)")
    args = ap.parse_args(argv)
    if not args.host.startswith("127."):  # before the (slow) imports: refuse at once
        print(f"error: the fake UR controller serves loopback addresses only (127.0.0.N), got {args.host!r}",
              file=sys.stderr)
        return 2
    from cell.sim.fake_ur.server import (CONTROL_PORT, DASHBOARD_PORT, GRIPPER_PORT, RTDE_PORT, SCRIPT_PORT,
                                         FakeUR)

    try:
        fake = FakeUR(args.host, rate_hz=args.rate, contact_z=args.contact_z, activation_time=args.activation_time)
        fake.gripper.set_object(args.object_width)
        fake.start()
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: cannot serve on {args.host}: {e.strerror or e}; another fake or service uses a port "
              f"({RTDE_PORT}, {SCRIPT_PORT}, {DASHBOARD_PORT}, {GRIPPER_PORT}, {CONTROL_PORT}); pick another 127.0.0.N",
              file=sys.stderr)
        return 2
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    print(f"fake UR5e controller on {args.host}: RTDE {RTDE_PORT}, script {SCRIPT_PORT}, dashboard "
          f"{DASHBOARD_PORT}, Robotiq {GRIPPER_PORT}, control {CONTROL_PORT}", file=sys.stderr, flush=True)
    print("ready", flush=True)
    done.wait()
    fake.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
