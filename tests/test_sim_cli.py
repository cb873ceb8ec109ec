"""`cell sim view` and `cell sim info` through click's CliRunner."""

import cv2
from click.testing import CliRunner

from cell.cli import cli


def test_sim_view_writes_each_kind_of_png(tmp_path):
    runner = CliRunner()
    for flag, name in (([], "rgb"), (["--depth"], "depth"), (["--seg"], "seg")):
        out = tmp_path / f"top_{name}.png"
        res = runner.invoke(cli, ["sim", "view", "--camera", "top", "-o", str(out), "--seed", "4", *flag])
        assert res.exit_code == 0, res.output
        img = cv2.imread(str(out))
        assert img is not None and img.shape == (480, 640, 3)
        assert img.std() > 3  # not a blank picture
        assert name in res.output


def test_sim_view_unknown_camera_is_one_line_error(tmp_path):
    res = CliRunner().invoke(cli, ["sim", "view", "--camera", "ceiling", "-o", str(tmp_path / "x.png")])
    assert res.exit_code == 1
    assert res.output.strip().splitlines() == ["error: no camera named 'ceiling' in cell 'sim'; it has: gripper, side, top"]
    assert not (tmp_path / "x.png").exists()


def test_sim_info_lists_the_parts_and_sampled_values():
    res = CliRunner().invoke(cli, ["sim", "info", "--seed", "7", "--sampled"])
    assert res.exit_code == 0, res.output
    for part in ("cable0", "terminal_1", "gripper", "camera side", "camera top", "camera gripper"):
        assert part in res.output
    assert "cable_length:" in res.output and "seed: 7" in res.output


def test_sim_set_overrides_a_config_value_and_rejects_bad_ones():
    runner = CliRunner()
    res = runner.invoke(cli, ["sim", "info", "--set", "sim.cable_count=2"])
    assert res.exit_code == 0, res.output
    assert "cable1" in res.output
    res = runner.invoke(cli, ["sim", "info", "--set", "sim.cable_count=9"])
    assert res.exit_code == 1 and "sim.cable_count" in res.output
    res = runner.invoke(cli, ["sim", "info", "--set", "nonsense"])
    assert res.exit_code == 2 and "KEY=VALUE" in res.output
