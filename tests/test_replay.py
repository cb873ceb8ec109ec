"""Replay camera: a video through depthai's host-only pipeline (ReplayVideo), and a plain folder of images."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest
import yaml

from cell.config import load_cell_config
from cell.devices import oak, replay
from cell.errors import ConfigError, DeviceError
from cell.geometry import pose_to_T

pytestmark = pytest.mark.timeout(60)

K = [[500.0, 0.0, 160.0], [0.0, 500.0, 120.0], [0.0, 0.0, 1.0]]


def frame_image(i: int) -> np.ndarray:
    """BGR 320×240 frame i: blue level 20·i, a white square whose x position encodes i."""
    img = np.zeros((240, 320, 3), np.uint8)
    img[:, :, 0] = 20 * i
    img[100:140, 20 + 25 * i: 60 + 25 * i] = 255
    return img


@pytest.fixture
def recording(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    depth = tmp_path / "depth"
    depth.mkdir()
    writer = cv2.VideoWriter(str(tmp_path / "clip.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10, (320, 240))
    for i in range(6):
        cv2.imwrite(str(folder / f"{i:03d}.png"), frame_image(i))
        cv2.imwrite(str(depth / f"{i:03d}.png"), np.full((240, 320), 400 + 10 * i, np.uint16))
        writer.write(frame_image(i))
    writer.release()
    return tmp_path


def write_cell(tmp_path, cameras: dict) -> "object":
    data = {"name": "replay-test", "robot": {"type": "ur", "host": "127.0.0.9"}, "gripper": {"type": "robotiq"},
            "cameras": cameras, "frames": {"top_camera": [0.35, -0.15, 0.95, 3.141593, 0.0, 0.0]}}
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_cell_config(path)


def test_folder_replay_in_order_looping_with_depth_and_pose(recording):
    cfg = write_cell(recording, {"top": {"type": "replay", "source": "frames", "depth_source": "depth", "K": K,
                                         "frame": "top_camera"}})
    cam = replay.build(cfg.cameras["top"], cfg, name="top")
    frames = [cam.grab() for _ in range(8)]
    for i, f in enumerate(frames):
        assert f.rgb.shape == (240, 320, 3) and f.rgb.dtype == np.uint8
        assert f.rgb[0, 0, 2] == 20 * (i % 6)  # BGR on disk → RGB in the Frame
        assert f.depth[5, 5] == pytest.approx((400 + 10 * (i % 6)) / 1000.0)
    assert np.allclose(frames[0].K, K)
    assert np.allclose(frames[0].T_base_cam, cfg.named_frame("top_camera"))
    assert frames[0].name == "top" and frames[1].stamp >= frames[0].stamp
    assert "6 images" in cam.status()
    cam.disconnect()
    with pytest.raises(DeviceError, match="not connected"):
        cam.grab()


def test_resize_scales_the_intrinsics_and_no_loop_ends(recording):
    cfg = write_cell(recording, {"top": {"type": "replay", "source": "frames", "K": K, "width": 160, "height": 120,
                                         "calibration_width": 320, "calibration_height": 240, "loop": False,
                                         "T_base_cam": [0, 0, 1, 0, 0, 0]}})
    cam = replay.build(cfg.cameras["top"], cfg, name="top")
    f = cam.grab()
    assert f.rgb.shape == (120, 160, 3)
    assert np.allclose(f.K, [[250, 0, 80], [0, 250, 60], [0, 0, 1]])
    for _ in range(5):
        cam.grab()
    with pytest.raises(DeviceError, match="ended after 6 frames"):
        cam.grab()


def test_eye_in_hand_pose_follows_the_robot(recording):
    class Robot:  # only the TCP pose is read
        pose = np.array([0.3, -0.1, 0.3, np.pi, 0.0, 0.0])

        def tcp_pose(self):
            return self.pose.copy()

    T_tcp_cam = [0.0, 0.05, -0.1, 0.0, 0.0, 0.3]
    cfg = write_cell(recording, {"hand": {"type": "replay", "source": "frames", "K": K, "T_tcp_cam": T_tcp_cam}})
    robot = Robot()
    cam = replay.build(cfg.cameras["hand"], cfg, name="hand", robot=robot)
    f1 = cam.grab()
    robot.pose = robot.pose + [0.1, 0, 0, 0, 0, 0]
    f2 = cam.grab()
    assert np.allclose(f1.T_base_cam, pose_to_T(Robot.pose) @ pose_to_T(T_tcp_cam))
    assert np.allclose(f2.T_base_cam[:3, 3] - f1.T_base_cam[:3, 3], [0.1, 0, 0])


def test_video_replays_through_the_host_only_depthai_pipeline(recording):
    cfg = write_cell(recording, {"top": {"type": "replay", "source": "clip.mp4", "K": K, "frame": "top_camera"}})
    cam = replay.build(cfg.cameras["top"], cfg, name="top")
    assert cam.mode == "depthai" and "ReplayVideo" in cam.status()
    seen = set()
    t_end = time.monotonic() + 10
    stamps = []
    while len(seen) < 4 and time.monotonic() < t_end:
        f = cam.grab()
        stamps.append(f.stamp)
        assert 0.0 <= f.stamp <= time.monotonic() - cam._t0  # the frame's own stamp, on the host clock
        assert f.rgb.shape == (240, 320, 3)
        assert np.allclose(f.K, K)
        # which frame: the white square's x position (robust to the codec's colour error)
        cols = np.where(f.rgb[120, :, 1] > 200)[0]
        seen.add(int(round((cols[0] - 20) / 25)))
        time.sleep(0.02)
    assert len(seen) >= 4 and seen <= set(range(6))
    assert len(set(stamps)) > 1
    cam.disconnect()
    assert not cam.is_connected


def test_config_mistakes_are_one_line_each(recording):
    def err(cam: dict) -> str:
        cfg = write_cell(recording, {"top": cam})
        with pytest.raises(ConfigError) as e:
            replay.build(cfg.cameras["top"], cfg, name="top")
        return str(e.value)

    assert "cameras.top: a replay camera needs intrinsics" in err({"type": "replay", "source": "frames", "frame": "top_camera"})
    assert "cameras.top.source:" in err({"type": "replay", "source": "nowhere", "K": K, "frame": "top_camera"})
    assert "exactly one of frame, T_base_cam, T_tcp_cam" in err(
        {"type": "replay", "source": "frames", "K": K, "frame": "top_camera", "T_base_cam": [0, 0, 1, 0, 0, 0]})
    assert "cameras.top.fps: unknown key" in err({"type": "replay", "source": "frames", "K": K, "frame": "top_camera", "fps": 3})
    assert "cell.yaml: cameras.top.calibration:" in err(
        {"type": "replay", "source": "frames", "calibration": "missing.yaml", "frame": "top_camera"})
    assert "is a placeholder" in err({"type": "replay", "source": "<recorded frames>", "K": K, "frame": "top_camera"})


def test_calibration_file(recording):
    (recording / "intr.yaml").write_text(yaml.safe_dump({"K": K, "dist": [0.1, 0, 0, 0, 0], "width": 640, "height": 480}))
    cfg = write_cell(recording, {"top": {"type": "replay", "source": "frames", "calibration": "intr.yaml",
                                         "frame": "top_camera"}})
    f = replay.build(cfg.cameras["top"], cfg, name="top").grab()
    assert np.allclose(f.K, [[250, 0, 80], [0, 250, 60], [0, 0, 1]])  # measured at 640×480, images are 320×240
    assert f.dist[0] == pytest.approx(0.1)


def test_oak_without_a_device_fails_with_a_clear_line(recording):
    cfg = write_cell(recording, {"wrist": {"type": "oak", "serial": "14442C10D13EABCE00", "width": 640, "height": 480,
                                           "frame": "top_camera"}})
    t0 = time.monotonic()
    with pytest.raises(DeviceError, match="cameras|no OAK device found") as e:
        oak.build(cfg.cameras["wrist"], cfg, name="wrist")
    assert "no OAK device found (serial 14442C10D13EABCE00" in str(e.value) and "\n" not in str(e.value)
    assert time.monotonic() - t0 < 10
