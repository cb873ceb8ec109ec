"""The sim world: randomisation samplers and their record, the built scene matching what was sampled, camera
noise, a connector riding on the cable's end, the real-time clock, and bad sim settings as one-line errors."""

import time

import numpy as np
import pytest

from cell.config import load_cell_config
from cell.devices.sim import open_sim_cell
from cell.errors import ConfigError
from cell.sim.randomize import sample_scene
from cell.sim.settings import SimSettings

WIDE = {"cable_length": [0.3, 0.6], "cable_diameter": [0.002, 0.006], "cable_young": [3e8, 3e9],
        "tip_bend_deg": [-45, 45], "cable_curvature": [-1, 1], "cable_rgb": True, "table_rgb": True,
        "table_texture": True, "light_intensity": [0.5, 1.5], "light_offset": [-0.2, 0.2],
        "camera_noise_std": [0, 4]}


def test_samplers_stay_in_range_record_everything_and_follow_the_seed():
    s = SimSettings.model_validate({"randomize": WIDE})
    draws = [sample_scene(s, np.random.default_rng(seed), seed) for seed in range(40)]
    lengths = [d.sampled["cable_length"] for d in draws]
    diameters = [d.sampled["cable_diameter"] for d in draws]
    assert all(0.3 <= v <= 0.6 for v in lengths) and np.ptp(lengths) > 0.2
    assert all(0.002 <= v <= 0.006 for v in diameters) and np.ptp(diameters) > 0.003
    assert {d.sampled["table_texture"] for d in draws} == {"flat", "checker", "gradient"}
    for d in draws:  # the record is what the scene is built from
        assert d.settings.cable.length == d.sampled["cable_length"]
        assert d.settings.cable.diameter == d.sampled["cable_diameter"]
        assert list(d.settings.cable.rgb) == d.sampled["cable_rgb"]
        assert d.camera_noise_std == d.sampled["camera_noise_std"]
    again = sample_scene(s, np.random.default_rng(7), 7)
    assert again.sampled == draws[7].sampled


def test_nominal_values_when_nothing_is_randomised():
    d = sample_scene(SimSettings(), np.random.default_rng(0))
    assert d.sampled["cable_length"] == 0.4 and d.sampled["cable_diameter"] == 0.002
    assert d.sampled["camera_noise_std"] == 0.0


def test_the_world_is_built_from_the_sampled_values():
    c = open_sim_cell(load_cell_config("sim"), seed=21, resolution=(64, 48), overrides={"sim": {"randomize": WIDE}})
    try:
        s = c.truth.sampled
        w = c.truth.world
        assert w.model.flex_radius[0] == pytest.approx(s["cable_diameter"] / 2)
        rest = w.info.rest_shapes["cable0"]
        assert np.linalg.norm(np.diff(rest, axis=0), axis=1).sum() == pytest.approx(s["cable_length"], rel=1e-6)
        # the plastic tip bend: the last segments turn by the sampled angle (beyond the body's curvature)
        seg = s["cable_length"] / (len(rest) - 1)
        n_bend = max(1, round(0.02 / seg))
        d0, d1 = rest[-n_bend - 1] - rest[-n_bend - 2], rest[-1] - rest[-2]
        turn = np.degrees(np.arctan2(np.cross(d0, d1)[2], d0[:2] @ d1[:2]))
        expected = s["tip_bend_deg"] + np.degrees(s["cable_curvature"] * seg * n_bend)
        assert turn == pytest.approx(expected, abs=0.5)
        # after settling, the cable lies on the table in its rest shape (elastic, so it keeps it)
        pts = c.truth.centreline()
        assert np.max(np.linalg.norm(pts - rest, axis=1)) < 0.003
        assert np.all(np.abs(pts[:, 2] - s["cable_diameter"] / 2) < 0.001)
    finally:
        c.close()


def test_camera_noise_has_the_sampled_strength():
    c = open_sim_cell(load_cell_config("sim"), seed=1, resolution=(160, 120),
                      overrides={"sim": {"randomize": {"camera_noise_std": [3.0, 3.0]}}})
    try:
        a = c.camera("top").grab().rgb.astype(float)
        b = c.camera("top").grab().rgb.astype(float)  # same scene, fresh noise
        assert np.std(a - b) / np.sqrt(2) == pytest.approx(3.0, rel=0.15)
    finally:
        c.close()


def test_connector_rides_on_the_cable_end_when_lifted():
    c = open_sim_cell(load_cell_config("sim"), seed=1, resolution=(64, 48),
                      overrides={"sim": {"cable": {"connector": {}},
                                         "randomize": {"cable_curvature": [0, 0], "tip_bend_deg": [0, 0]}}})
    try:
        T0 = c.truth.connector_T()
        assert T0 is not None
        tip0 = c.truth.tip_pose().position
        offset0 = T0[:3, :3].T @ (tip0 - T0[:3, 3])  # the cable end in the housing's frame
        pts = c.truth.centreline()
        grasp = pts[-6]
        down = [np.pi, 0, 0]
        for pose in ([*(grasp + [0, 0, 0.04]), *down], [*grasp, *down]):
            c.robot.move_l(pose, 0.3, 1.5)
            while not c.robot.motion_done():
                c.clock.advance(0.02)
        c.gripper.move(0.0, 0.05, 10.0)
        while not c.gripper.motion_done():
            c.clock.advance(0.02)
        c.robot.move_l([*(grasp + [0, 0, 0.06]), *down], 0.1, 1.0)
        while not c.robot.motion_done():
            c.clock.advance(0.02)
        c.clock.advance(0.5)
        T1 = c.truth.connector_T()
        tip1 = c.truth.tip_pose().position
        assert T1[2, 3] - T0[2, 3] > 0.02  # the housing came up with the cable
        offset1 = T1[:3, :3].T @ (tip1 - T1[:3, 3])
        assert np.linalg.norm(offset1 - offset0) < 0.001  # still on the end, to a millimetre
        assert "connector0" in c.truth.masks("top")
    finally:
        c.close()


def test_realtime_clock_paces_to_wall_time():
    c = open_sim_cell(load_cell_config("sim"), seed=0, resolution=(32, 24), overrides={"sim": {"realtime": True}})
    try:
        t0 = time.monotonic()
        for _ in range(10):
            c.clock.advance(0.02)
        assert time.monotonic() - t0 >= 0.18
        assert c.clock.now() == pytest.approx(0.2, abs=1e-9)
    finally:
        c.close()


def test_bad_sim_settings_are_one_line_errors_naming_the_key():
    cfg = load_cell_config("sim")
    with pytest.raises(ConfigError) as e:
        open_sim_cell(cfg, overrides={"sim": {"cable": {"diameter": -1}}})
    assert "sim.cable.diameter" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="randomize.cable_length"):
        open_sim_cell(cfg, overrides={"sim": {"randomize": {"cable_length": [0.6, 0.3]}}})
    with pytest.raises(ConfigError, match="frames: the sim cell needs frame"):
        open_sim_cell(cfg, overrides={"cameras": {"top": {"frame": "nowhere"}}})
    # an unknown key is answered with the keys that are allowed there, a validator's message without pydantic's
    # "Value error, " in front
    with pytest.raises(ConfigError, match=r"sim\.tabel_rgb: unknown key; allowed: timestep, .*table_rgb"):
        open_sim_cell(cfg, overrides={"sim": {"tabel_rgb": [1, 1, 1]}})
    with pytest.raises(ConfigError, match=r"cameras\.top: a sim camera needs exactly one of") as e:
        open_sim_cell(cfg, overrides={"cameras": {"top": {"T_tcp_cam": [0, 0, 0.1, 0, 0, 0]}}})
    assert "Value error" not in str(e.value)


def test_an_unstable_world_is_a_device_error_not_a_silent_reset():
    from cell.errors import DeviceError

    c = open_sim_cell(load_cell_config("sim"), seed=0, resolution=(32, 24))
    try:
        w = c.truth.world
        w.data.qvel[0] = np.nan  # blow the state up
        with pytest.raises(DeviceError, match="unstable"):
            c.clock.advance(0.02)
    finally:
        c.close()


def test_several_wires_lie_side_by_side_each_with_its_own_mask_and_record():
    c = open_sim_cell(load_cell_config("sim"), seed=4, resolution=(320, 240),
                      overrides={"sim": {"cable_count": 3, "cable": {"diameter": 0.004}}})
    try:
        t = c.truth
        assert t.cables == ["cable0", "cable1", "cable2"]
        starts = np.array([t.centreline(k)[0] for k in t.cables])
        np.testing.assert_allclose(np.diff(starts[:, 1]), 0.04, atol=1e-3)  # clamps 4 cm apart
        for a in range(3):  # no two wires touch
            for b in range(a + 1, 3):
                d = np.linalg.norm(t.centreline(t.cables[a])[:, None] - t.centreline(t.cables[b])[None], axis=2)
                assert d.min() > 0.01
        masks = t.masks("top")
        assert {"cable0", "cable1", "cable2"} <= set(masks)
        assert not (masks["cable0"] & masks["cable1"]).any()
        lengths = [w["length"] for w in t.sampled["cables"]]
        assert len(set(lengths)) == 3 and lengths[0] == t.sampled["cable_length"]
        rgb = c.camera("top").grab().rgb
        colours = [rgb[masks[k]].mean(axis=0) for k in t.cables]
        assert min(np.linalg.norm(colours[0] - colours[1]), np.linalg.norm(colours[1] - colours[2])) > 40
        assert t.inserted_depth("terminal_1") == 0.0 and not t.is_secured("terminal_1")
    finally:
        c.close()
