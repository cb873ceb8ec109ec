"""Sim cameras: every camera's ground-truth cable mask lies where the projected 3D centreline says; frames carry
metric depth, intrinsics and the eye-in-hand extrinsics; one seed renders identically, another differently."""

import cv2
import numpy as np
import pytest

from cell.config import load_cell_config
from cell.devices.sim import open_sim_cell
from cell.geometry import inv, transform_points


def _dense(points: np.ndarray, n: int = 400) -> np.ndarray:
    s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    u = np.linspace(0, s[-1], n)
    return np.column_stack([np.interp(u, s, points[:, k]) for k in range(3)])


def _project(frame, pts_base):
    p = transform_points(inv(frame.T_base_cam), pts_base)
    uv = (frame.K @ (p / p[:, 2:3]).T).T[:, :2]
    return uv, p[:, 2]


@pytest.fixture(scope="module")
def cell():
    # 4 mm wire so that a fixed 320×240 top view still covers whole pixels of it
    c = open_sim_cell(load_cell_config("sim"), seed=5, resolution=(320, 240),
                      overrides={"sim": {"cable": {"diameter": 0.004}}})
    c.robot.move_l(c.pose("above_warehouse"), 0.5, 2.0)
    while not c.robot.motion_done():
        c.clock.advance(0.02)
    c.clock.advance(0.3)
    yield c
    c.close()


@pytest.mark.parametrize("camera", ["gripper", "side", "top"])
def test_cable_mask_lies_on_projected_centreline(cell, camera):
    frame = cell.camera(camera).grab()
    mask = cell.truth.masks(camera)["cable0"]
    assert mask.sum() > 30, f"{camera}: the cable is not in view"
    uv, z = _project(frame, _dense(cell.truth.centreline()))
    h, w = mask.shape
    inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
    assert inside.sum() > 50
    px = np.rint(uv[inside]).astype(int)
    near_mask = cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    on = near_mask[px[:, 1], px[:, 0]].mean()
    assert on > 0.9, f"{camera}: only {on:.0%} of the projected centreline falls on the cable's mask"
    # and the other way round: the mask hugs the drawn centreline
    line = np.zeros_like(mask, dtype=np.uint8)
    cv2.polylines(line, [np.rint(uv[inside]).astype(np.int32)], False, 1, 1)
    dist = cv2.distanceTransform(1 - line, cv2.DIST_L2, 3)
    assert np.percentile(dist[mask], 95) < 4.0


def test_depth_is_metric_and_agrees_with_geometry(cell):
    frame = cell.camera("top").grab()
    assert frame.depth is not None and frame.depth.dtype == np.float32
    # the table top (z = 0) seen by a camera looking straight down from 0.95 m
    T = frame.T_base_cam
    h, w = frame.depth.shape
    table_depth = frame.depth[h // 2 - 5:h // 2 + 5, w // 2 - 5:w // 2 + 5]
    mask = cell.truth.masks("top")["table"][h // 2 - 5:h // 2 + 5, w // 2 - 5:w // 2 + 5]
    assert mask.all()
    np.testing.assert_allclose(table_depth, T[2, 3], atol=0.003)
    assert frame.K[0, 0] == pytest.approx(frame.K[1, 1]) and frame.K[0, 2] == pytest.approx((w - 1) / 2)


def test_gripper_camera_moves_with_the_hand(cell):
    cam = cell.camera("gripper")
    f0 = cam.grab()
    T_base_tcp = cell.truth.world.hand_T()
    np.testing.assert_allclose(f0.T_base_cam, T_base_tcp @ cam.T_tcp_cam, atol=1e-9)
    cell.robot.move_l(cell.robot.tcp_pose() + [0.03, 0, 0, 0, 0, 0], 0.5, 2.0)
    while not cell.robot.motion_done():
        cell.clock.advance(0.02)
    f1 = cam.grab()
    assert np.linalg.norm(f1.T_base_cam[:3, 3] - f0.T_base_cam[:3, 3] - [0.03, 0, 0]) < 1e-3
    assert f1.stamp > f0.stamp
    assert f1.stamp == pytest.approx(cell.clock.now())  # cell-clock seconds


def _renders(seed):
    c = open_sim_cell(load_cell_config("sim"), seed=seed, resolution=(96, 72))
    try:
        c.clock.advance(0.1)
        return {n: cam.grab().rgb for n, cam in c.cameras.items()}, dict(c.truth.sampled)
    finally:
        c.close()


def test_same_seed_same_renders_other_seed_different():
    a, sa = _renders(11)
    b, sb = _renders(11)
    c, sc = _renders(12)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    assert sa == sb and sa != sc
    assert any(not np.array_equal(a[n], c[n]) for n in a)
    assert {"cable_length", "cable_diameter", "tip_bend_deg", "table_rgb", "light_intensity",
            "camera_noise_std", "seed"} <= set(sa)
