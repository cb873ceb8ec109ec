import numpy as np
import pytest

from cell import geometry as g


def test_pose_round_trip_and_inverse():
    pose = np.array([0.3, -0.2, 0.4, 0.1, -2.0, 0.5])
    T = g.pose_to_T(pose)
    np.testing.assert_allclose(g.T_to_pose(T), pose, atol=1e-12)
    np.testing.assert_allclose(T @ g.inv(T), np.eye(4), atol=1e-12)


def test_pose_error_and_interpolation():
    a = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    b = np.array([0.1, 0.0, 0.0, 0.0, 0.0, np.pi / 2])
    mid = g.interpolate_pose(a, b, 0.5)
    dp, dr = g.pose_error(mid, b)
    assert dp == pytest.approx(0.05)
    assert dr == pytest.approx(np.pi / 4)


def test_bad_pose_rejected():
    with pytest.raises(ValueError, match="6 finite numbers"):
        g.pose_to_T([0, 0, np.nan, 0, 0, 0])
