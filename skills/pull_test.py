"""`pull_test`: pull the secured wire back out of the hole and prove by force that it is held (seed 001 Fig. 7).

The fingers squeeze harder, the wrist sensor is zeroed, and the gripper backs off along the hole axis by
``distance`` at ``speed`` while the force along the axis (positive = the wire pulls the gripper back towards
the hole) is logged each tick. A held wire resists: the force rises past ``force_threshold`` and the pull
stops there (so a stiff clamp never reaches the protective-stop force); then the gripper eases back to
where the pull began, so the wire is not left under tension when the fingers open. A wire that is not held
slides out with no more than friction. The trace is kept as artifacts: CSV (t s, Fx, Fy, Fz, F_axis N) and a PNG plot.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from cell.geometry import T_to_pose, pose_to_T
from skills._dlo import hole_frame
from skills.base import Skill
from skills.registry import register


@register("pull_test")
class PullTest(Skill):
    """Pull ``distance`` back along the hole axis; success when the wire resists with ``force_threshold`` N.

    Measures the largest axial force (``max_force_n``), the pull distance covered (``pulled_m``) and the
    samples taken. Artifacts: ``force_trace`` CSV and ``force_plot`` PNG. Fails with ``pull_test_failed``
    when the force stays below the threshold (the wire is not held), ``unknown_hole`` for a missing frame.
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        hole: str = Field("terminal_1", description="hole the wire is in; its frame gives the pull axis")
        distance: float = Field(0.01, gt=0, description="pull distance, m")
        speed: float = Field(0.01, gt=0, description="pull speed, m/s")
        force_threshold: float = Field(2.0, gt=0, description="axial force that proves the wire is held, N")
        stop_factor: float = Field(1.5, ge=1, description="stop pulling at stop_factor × threshold")
        grip_force: float = Field(40.0, gt=0, description="grip force during the pull, N")

    causes = ("unknown_hole", "pull_test_failed")

    def run(self):
        p = self.params
        axis = hole_frame(self, p.hole)[:3, 2]
        robot, gripper = self.cell.robot, self.cell.gripper
        gripper.move(0.0, 0.05, p.grip_force)
        yield
        yield from self.wait_until(gripper.motion_done, 3.0, what="the fingers did not settle")
        yield from self.wait_seconds(0.2)
        robot.zero_ft_sensor()
        start = pose_to_T(robot.tcp_pose())
        goal = start.copy()
        goal[:3, 3] -= p.distance * axis
        robot.move_l(T_to_pose(goal), p.speed, 0.5)
        t0 = self.cell.clock.now()
        trace = []
        self.feedback("pulling")
        yield
        while True:
            f = robot.tcp_force()[:3]
            axial = float(f @ axis)
            trace.append((self.cell.clock.now() - t0, *f.tolist(), axial))
            if axial >= p.force_threshold * p.stop_factor:
                robot.stop_l()
                break
            if robot.motion_done():
                break
            if self.cell.clock.now() - t0 > 5.0 + p.distance / p.speed:
                break
            yield
        yield from self.wait_until(robot.motion_done, 2.0)
        pulled = float((start[:3, 3] - robot.tcp_pose()[:3]) @ axis)
        # ease off: back to where the pull started, so the wire is not left under tension for the release
        yield from self.move_and_wait(T_to_pose(start), p.speed, 0.5)
        data = np.array(trace)
        max_force = float(data[:, 4].max()) if len(data) else 0.0
        self.measure(max_force_n=max_force, pulled_m=pulled, samples=len(data), threshold_n=p.force_threshold)
        self._save_trace(data)
        if max_force < p.force_threshold:
            self.fail("pull_test_failed", f"the wire resisted with only {max_force:.2f} N "
                                          f"(< {p.force_threshold:g} N): it is not held")

    def _save_trace(self, data: np.ndarray) -> None:
        header = "t_s,fx_n,fy_n,fz_n,f_axis_n"
        self.save_artifact("force_trace", "pull.csv",
                           lambda path: np.savetxt(path, data.reshape(-1, 5), delimiter=",", header=header,
                                                   comments="", fmt="%.5f"))
        self.save_image("force_plot", "pull.png", force_plot(data, self.params.force_threshold))


def force_plot(data: np.ndarray, threshold: float, size: tuple[int, int] = (480, 300)) -> np.ndarray:
    """A small RGB line plot of the axial force (N) over time (s) with the threshold drawn dashed."""
    import cv2

    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 50, 15, 25, 35
    t = data[:, 0] if len(data) else np.array([0.0, 1.0])
    f = data[:, 4] if len(data) else np.array([0.0, 0.0])
    t_max = max(float(t.max()), 1e-3)
    f_lo = min(0.0, float(f.min()))
    f_hi = max(threshold * 1.6, float(f.max()) * 1.1)

    def xy(ti, fi):
        x = left + (w - left - right) * ti / t_max
        y = h - bottom - (h - top - bottom) * (fi - f_lo) / (f_hi - f_lo)
        return int(round(x)), int(round(y))

    cv2.rectangle(img, (left, top), (w - right, h - bottom), (0, 0, 0), 1)
    y_thr = xy(0, threshold)[1]
    for x in range(left, w - right, 12):
        cv2.line(img, (x, y_thr), (min(x + 6, w - right), y_thr), (200, 0, 0), 1)
    pts = np.array([xy(a, b) for a, b in zip(t, f)], np.int32)
    if len(pts) > 1:
        cv2.polylines(img, [pts], False, (0, 90, 200), 2)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, "pull force along the hole axis (N)", (left, 17), font, 0.45, (0, 0, 0), 1)
    cv2.putText(img, f"{f_hi:.1f}", (5, top + 5), font, 0.4, (0, 0, 0), 1)
    cv2.putText(img, f"{f_lo:.1f}", (5, h - bottom), font, 0.4, (0, 0, 0), 1)
    cv2.putText(img, f"threshold {threshold:g} N", (w - right - 130, y_thr - 5), font, 0.4, (200, 0, 0), 1)
    cv2.putText(img, f"t (s), 0 .. {t_max:.2f}", (left, h - 12), font, 0.4, (0, 0, 0), 1)
    return img
