"""UR5e FK/IK: round trips, the known zero pose, solution count, nearest choice, unreachable refused."""

import numpy as np
import pytest

from cell import kinematics as kin
from cell.errors import UnreachableError
from cell.geometry import pose_to_T


def test_fk_zero_pose_matches_ur5e_controller():
    # All joints at 0: the arm lies along −x of the base: x = a2 + a3, y = −(d4 + d6), z = d1 − d5.
    T = kin.fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-4)


def test_ik_all_reproduces_random_poses():
    rng = np.random.default_rng(1)
    n_full = 0
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 6)
        T = kin.fk(q)
        sols = kin.ik_all(T)
        assert sols, f"no IK solution for a pose made by FK of {q}"
        for s in sols:
            Ts = kin.fk(s)
            np.testing.assert_allclose(Ts, T, atol=1e-6)
        # the generating q is among the solutions (up to 2π)
        d = [np.max(np.abs(np.angle(np.exp(1j * (s - q))))) for s in sols]
        assert min(d) < 1e-6
        n_full += len(sols) == 8
    assert n_full > 150  # a generic pose has 8 solutions


def test_ik_picks_solution_nearest_q_near():
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 6)
        q_near = q + rng.uniform(-0.05, 0.05, 6)
        got = kin.ik(kin.fk(q), q_near)
        np.testing.assert_allclose(got, q, atol=1e-6)


def test_ik_keeps_joint_turns_near_q_near_and_inside_limits():
    q = np.array([0.3, -1.2, 1.5, -1.9, -1.57, 0.2])
    q_near = q + np.array([-2 * np.pi, 0, 0, 0, 0, -2 * np.pi])  # wound a full turn on joints 1 and 6
    got = kin.ik(kin.fk(q), q_near)
    np.testing.assert_allclose(got, q_near, atol=1e-6)
    assert np.all(np.abs(got) <= 2 * np.pi)


def test_unreachable_pose_is_refused_with_a_clear_message():
    T = pose_to_T([1.5, 0.0, 0.3, np.pi, 0, 0])  # 1.5 m away: beyond the 0.85 m reach
    assert kin.ik_all(T) == []
    with pytest.raises(UnreachableError, match="out of the UR5e's reach"):
        kin.ik(T)


def test_joint_limits_refuse_solutions():
    q = np.array([0.3, -1.2, 1.5, -1.9, -1.57, 0.2])
    with pytest.raises(UnreachableError, match="joint limits"):
        kin.ik(kin.fk(q), q, q_min=np.full(6, -0.1), q_max=np.full(6, 0.1))


def test_tcp_offset_round_trip():
    offset = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]
    q = np.array([0.1, -1.3, 1.6, -1.8, -1.57, 0.4])
    pose = kin.fk_pose(q, offset)
    # the TCP lies 0.15 m along the flange z axis
    Tf = kin.fk(q)
    np.testing.assert_allclose(pose[:3], Tf[:3, 3] + 0.15 * Tf[:3, 2], atol=1e-9)
    np.testing.assert_allclose(kin.ik_pose(pose, q, offset), q, atol=1e-6)
