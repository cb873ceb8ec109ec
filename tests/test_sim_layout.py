"""The default cell's named poses and frames agree with each other (pure geometry, no physics): every pose is
reachable, `above_hole` puts a 3 cm stick-out tip 2 cm before the hole on its axis, `correction` puts it in view
of the side and gripper cameras, and the stored wire lies in the gripper camera's view from `above_warehouse`."""

import numpy as np
import pytest

from cell import kinematics as kin
from cell.config import load_cell_config
from cell.geometry import inv, pose_to_T, transform_points
from cell.sim.parts.cameras import intrinsics
from cell.sim.settings import SimCameraOptions

STICK_OUT = 0.03  # m of wire beyond the TCP along TCP +x, the grasp distance the poses are laid out for


@pytest.fixture(scope="module")
def cfg():
    return load_cell_config("sim")


def _camera(cfg, name, T_base_tcp=None):
    opt = SimCameraOptions.model_validate(cfg.cameras[name].model_dump())
    K = intrinsics(opt.width, opt.height, opt.fovy)
    T = cfg.named_frame(opt.frame) if opt.frame else T_base_tcp @ pose_to_T(opt.T_tcp_cam)
    return K, T, opt


def _in_view(cfg, name, point, T_base_tcp=None, margin=20):
    K, T, opt = _camera(cfg, name, T_base_tcp)
    p = transform_points(inv(T), point[None])[0]
    if p[2] <= 0:
        return False
    u, v = (K @ (p / p[2]))[:2]
    return margin <= u <= opt.width - margin and margin <= v <= opt.height - margin


def _tip(pose):
    T = pose_to_T(pose)
    return T[:3, 3] + STICK_OUT * T[:3, 0], T


@pytest.mark.parametrize("name", ["home", "above_warehouse", "correction", "above_hole"])
def test_every_named_pose_is_reachable(cfg, name):
    T_flange_tcp = pose_to_T(cfg.robot.options()["tcp_offset"])
    q = kin.ik(pose_to_T(cfg.named_pose(name)) @ inv(T_flange_tcp), [np.pi, -1.9, 1.9, -1.57, -1.57, 0])
    assert np.all(np.abs(q) <= 2 * np.pi)


def test_above_hole_puts_the_tip_before_the_hole_on_its_axis(cfg):
    tip, _ = _tip(cfg.named_pose("above_hole"))
    H = cfg.named_frame("hole_terminal_1")
    local = transform_points(inv(H), tip[None])[0]
    np.testing.assert_allclose(local, [0, 0, -0.02], atol=1e-3)


def test_correction_tip_is_in_view_of_side_and_gripper_cameras(cfg):
    tip, T_base_tcp = _tip(cfg.named_pose("correction"))
    assert _in_view(cfg, "side", tip)
    assert _in_view(cfg, "gripper", tip, T_base_tcp)


def test_the_stored_wire_is_in_view_from_above_warehouse_and_the_top_camera(cfg):
    W = cfg.named_frame("warehouse")
    _, T_base_tcp = _tip(cfg.named_pose("above_warehouse"))
    for s in (0.2, 0.3, 0.4):  # along the wire from the clamp
        p = W[:3, 3] + s * W[:3, 0]
        assert _in_view(cfg, "gripper", p, T_base_tcp)
        assert _in_view(cfg, "top", p)
