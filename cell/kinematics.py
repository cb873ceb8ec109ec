"""UR5e forward and analytic inverse kinematics (public DH parameters), plus TCP-offset helpers.

Frames: ``T_base_flange`` is the tool flange in the controller's ``base`` frame (the frame ur_rtde's
``getActualTCPPose`` uses with a zero TCP offset; ROS's ``base_link`` is this frame turned 180° about z).
Standard DH (Denavit–Hartenberg): T_{i-1,i} = Rz(θi) · Tz(di) · Tx(ai) · Rx(αi), metres and radians.

Inverse kinematics is the closed-form solution for the UR wrist geometry (three parallel shoulder/elbow/
wrist-1 axes): up to 8 solutions = 2 shoulder (θ1) × 2 wrist (θ5) × 2 elbow (θ3) branches.

Derivation used below (frame 1 = after joint 1; z1 is horizontal):
- wrist centre p05 = p06 − d6·z6 lies at distance d4 from the plane through the base axis spanned by
  z0 and the arm, so  p05x·sinθ1 − p05y·cosθ1 = d4   → θ1 = φ + asin(d4/r) or φ + π − asin(d4/r).
- z1 = (sinθ1, −cosθ1, 0) written in flange coordinates is (s5·c6, −s5·s6, c5) → θ5 from c5, θ6 from the rest.
- with θ1, θ5, θ6 known, T14 = T01⁻¹ · T06 · (T45 · T56)⁻¹ is a planar 3R chain → θ3 (law of cosines), θ2, θ4.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cell.errors import UnreachableError
from cell.geometry import inv, pose_to_T, T_to_pose

#: UR5e DH parameters (metres, radians), from Universal Robots' published table.
D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])

#: Joint limits of every UR5e joint (radians): ±360°.
Q_MIN = np.full(6, -2 * np.pi)
Q_MAX = np.full(6, 2 * np.pi)

_SINGULAR = 1e-9


def _dh(i: int, theta: float) -> np.ndarray:
    """T_{i-1,i} of joint i (0-based) at angle ``theta``."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(ALPHA[i]), np.sin(ALPHA[i])
    return np.array([
        [ct, -st * ca, st * sa, A[i] * ct],
        [st, ct * ca, -ct * sa, A[i] * st],
        [0.0, sa, ca, D[i]],
        [0.0, 0.0, 0.0, 1.0],
    ])


def fk(q: Sequence[float]) -> np.ndarray:
    """Forward kinematics: joint angles (6, radians) → T_base_flange (4×4, metres)."""
    qa = np.asarray(q, dtype=float)
    if qa.shape != (6,):
        raise ValueError(f"fk needs 6 joint angles, got shape {qa.shape}")
    T = np.eye(4)
    for i in range(6):
        T = T @ _dh(i, qa[i])
    return T


def _wrap(a: float) -> float:
    """Angle in (−π, π]."""
    return float(np.arctan2(np.sin(a), np.cos(a)))


def ik_all(T_base_flange: np.ndarray, q6_singular: float = 0.0) -> list[np.ndarray]:
    """Every closed-form IK solution of a flange pose, each joint wrapped to (−π, π].

    ``q6_singular`` is the wrist-3 angle chosen when the wrist is singular (θ5 ≈ 0, where only θ4+θ6 is
    determined). Returns an empty list when the pose is out of reach.
    """
    T = np.asarray(T_base_flange, dtype=float)
    p06 = T[:3, 3]
    z6 = T[:3, 2]
    p05 = p06 - D[5] * z6
    r = float(np.hypot(p05[0], p05[1]))
    if r < abs(D[3]) or r < 1e-12:
        return []  # wrist centre inside the cylinder around the base axis (shoulder singular / unreachable)
    phi = float(np.arctan2(p05[1], p05[0]))
    asin_term = float(np.arcsin(np.clip(D[3] / r, -1.0, 1.0)))
    sols: list[np.ndarray] = []
    for t1 in (phi + asin_term, phi + np.pi - asin_term):
        s1, c1 = np.sin(t1), np.cos(t1)
        c5 = (p06[0] * s1 - p06[1] * c1 - D[3]) / D[5]
        if abs(c5) > 1.0 + 1e-9:
            continue
        c5 = float(np.clip(c5, -1.0, 1.0))
        for t5 in (np.arccos(c5), -np.arccos(c5)):
            s5 = np.sin(t5)
            z1_in_6 = T[:3, :3].T @ np.array([s1, -c1, 0.0])
            if abs(s5) < _SINGULAR:
                t6 = q6_singular
            else:
                t6 = float(np.arctan2(-z1_in_6[1] / s5, z1_in_6[0] / s5))
            T14 = inv(_dh(0, t1)) @ T @ inv(_dh(4, t5) @ _dh(5, t6))
            x, y = T14[0, 3], T14[1, 3]
            c3 = (x * x + y * y - A[1] ** 2 - A[2] ** 2) / (2 * A[1] * A[2])
            if abs(c3) > 1.0 + 1e-9:
                continue
            c3 = float(np.clip(c3, -1.0, 1.0))
            for t3 in (np.arccos(c3), -np.arccos(c3)):
                t2 = np.arctan2(y, x) - np.arctan2(A[2] * np.sin(t3), A[1] + A[2] * np.cos(t3))
                t234 = np.arctan2(T14[1, 0], T14[0, 0])
                t4 = t234 - t2 - t3
                sols.append(np.array([_wrap(v) for v in (t1, t2, t3, t4, t5, t6)]))
    # drop solutions that do not reproduce the pose (numerical edge cases at branch boundaries)
    good = []
    for q in sols:
        Tq = fk(q)
        if np.linalg.norm(Tq[:3, 3] - T[:3, 3]) < 1e-6 and np.linalg.norm(Tq[:3, :3] - T[:3, :3]) < 1e-6:
            good.append(q)
    return good


def _nearest_in_limits(q: np.ndarray, q_near: np.ndarray, q_min: np.ndarray, q_max: np.ndarray) -> np.ndarray | None:
    """The 2π-equivalent of ``q`` closest to ``q_near`` joint by joint, inside the limits (None if none)."""
    out = np.empty(6)
    for j in range(6):
        base = q[j] + 2 * np.pi * np.round((q_near[j] - q[j]) / (2 * np.pi))
        cands = [base + k * 2 * np.pi for k in (-1, 0, 1)]
        cands = [c for c in cands if q_min[j] - 1e-9 <= c <= q_max[j] + 1e-9]
        if not cands:
            return None
        out[j] = min(cands, key=lambda c: abs(c - q_near[j]))
    return out


def ik(T_base_flange: np.ndarray, q_near: Sequence[float] | None = None,
       q_min: Sequence[float] | None = None, q_max: Sequence[float] | None = None) -> np.ndarray:
    """The IK solution closest to ``q_near`` (max-norm of the joint change) within the joint limits.

    Args:
        T_base_flange: 4×4 flange pose in the base frame (metres).
        q_near: the current joints (radians); default all zero.
        q_min, q_max: joint limits (radians); default ±2π.
    Raises:
        UnreachableError: no solution, or none inside the joint limits.
    """
    qn = np.zeros(6) if q_near is None else np.asarray(q_near, dtype=float)
    lo = Q_MIN if q_min is None else np.asarray(q_min, dtype=float)
    hi = Q_MAX if q_max is None else np.asarray(q_max, dtype=float)
    sols = ik_all(T_base_flange, q6_singular=float(qn[5]))
    if not sols:
        p = np.round(np.asarray(T_base_flange)[:3, 3], 4).tolist()
        raise UnreachableError(f"robot: flange pose at {p} m is out of the UR5e's reach (no IK solution); "
                               "move the target closer to the base")
    best, best_cost = None, np.inf
    for q in sols:
        qq = _nearest_in_limits(q, qn, lo, hi)
        if qq is None:
            continue
        cost = float(np.max(np.abs(qq - qn)))
        if cost < best_cost:
            best, best_cost = qq, cost
    if best is None:
        raise UnreachableError("robot: every IK solution of the target violates the joint limits; "
                               "choose a target orientation closer to the current one")
    return best


# --- TCP offset -------------------------------------------------------------------------------

def tcp_to_flange(T_base_tcp: np.ndarray, T_flange_tcp: np.ndarray) -> np.ndarray:
    """T_base_flange from a TCP pose and the TCP offset T_flange_tcp (the robot's set_tcp)."""
    return np.asarray(T_base_tcp) @ inv(T_flange_tcp)


def flange_to_tcp(T_base_flange: np.ndarray, T_flange_tcp: np.ndarray) -> np.ndarray:
    """T_base_tcp from a flange pose and the TCP offset T_flange_tcp."""
    return np.asarray(T_base_flange) @ np.asarray(T_flange_tcp)


def tcp_offset_T(offset: Sequence[float]) -> np.ndarray:
    """T_flange_tcp from a UR TCP offset vector [x, y, z, rx, ry, rz] (metres, axis-angle)."""
    return pose_to_T(offset)


def fk_pose(q: Sequence[float], tcp_offset: Sequence[float] = (0, 0, 0, 0, 0, 0)) -> np.ndarray:
    """TCP pose as a UR pose vector for joints ``q`` and a TCP offset (what getActualTCPPose reports)."""
    return T_to_pose(flange_to_tcp(fk(q), tcp_offset_T(tcp_offset)))


def ik_pose(pose: Sequence[float], q_near: Sequence[float] | None = None,
            tcp_offset: Sequence[float] = (0, 0, 0, 0, 0, 0)) -> np.ndarray:
    """Joints reaching a TCP pose vector with a TCP offset, closest to ``q_near``; raises UnreachableError."""
    return ik(tcp_to_flange(pose_to_T(pose), tcp_offset_T(tcp_offset)), q_near)
