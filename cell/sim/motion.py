"""Trajectories the simulated robot's commanded TCP follows (pure numpy; evaluated every physics step).

- `Trapezoid`: a trapezoidal (or triangular) velocity profile over a path length: the UR controller's moveL
  and moveJ timing with speed and acceleration.
- `LinearPath`: Cartesian straight line with quaternion slerp (moveL).
- `JointPath`: straight line in joint space mapped through FK (moveJ).
Quaternions are MuJoCo's (w, x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Rotation converts to path length at this lever arm (m/rad), so a pure rotation takes time too.
ROT_RADIUS = 0.1


@dataclass
class Trapezoid:
    length: float  # path length (m or rad)
    vmax: float
    amax: float

    def __post_init__(self) -> None:
        self.vmax = max(self.vmax, 1e-6)
        self.amax = max(self.amax, 1e-6)
        t_acc = self.vmax / self.amax
        d_acc = 0.5 * self.amax * t_acc**2
        if 2 * d_acc >= self.length:  # triangular: never reaches vmax
            self.t_acc = float(np.sqrt(max(self.length, 0.0) / self.amax))
            self.v_peak = self.amax * self.t_acc
            self.t_flat = 0.0
        else:
            self.t_acc = t_acc
            self.v_peak = self.vmax
            self.t_flat = (self.length - 2 * d_acc) / self.vmax
        self.duration = 2 * self.t_acc + self.t_flat

    def s(self, t: float) -> float:
        """Distance travelled at time t ∈ [0, duration]."""
        if self.length <= 0 or t >= self.duration:
            return self.length
        if t <= 0:
            return 0.0
        a, ta, tf = self.amax, self.t_acc, self.t_flat
        if t < ta:
            return 0.5 * a * t * t
        d_acc = 0.5 * a * ta * ta
        if t < ta + tf:
            return d_acc + self.v_peak * (t - ta)
        td = self.duration - t
        return self.length - 0.5 * a * td * td

    def u(self, t: float) -> float:
        """Fraction of the path done at time t, in [0, 1]."""
        return 1.0 if self.length <= 0 else float(np.clip(self.s(t) / self.length, 0.0, 1.0))

    def u_many(self, t: np.ndarray) -> np.ndarray:
        """`u` at many times (vectorised)."""
        t = np.asarray(t, float)
        if self.length <= 0:
            return np.ones_like(t)
        a, ta, tf, T = self.amax, self.t_acc, self.t_flat, self.duration
        tc = np.clip(t, 0.0, T)
        td = T - tc
        s = np.where(tc < ta, 0.5 * a * tc * tc,
                     np.where(tc < ta + tf, 0.5 * a * ta * ta + self.v_peak * (tc - ta), self.length - 0.5 * a * td * td))
        return np.clip(s / self.length, 0.0, 1.0)


def quat_from_R(R: np.ndarray) -> np.ndarray:
    """3×3 rotation → unit quaternion (w, x, y, z) (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def R_from_quat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(np.clip(d, -1, 1))
    return (np.sin((1 - u) * th) * q0 + np.sin(u * th) * q1) / np.sin(th)


def slerp_many(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """`slerp` for many fractions at once: (n,) → (n, 4)."""
    if np.dot(q0, q1) < 0:
        q1 = -q1
    d = float(np.clip(np.dot(q0, q1), -1.0, 1.0))
    u = np.asarray(u, float)[:, None]
    if d > 0.9995:
        q = q0 + u * (q1 - q0)
    else:
        th = np.arccos(d)
        q = (np.sin((1 - u) * th) * q0 + np.sin(u * th) * q1) / np.sin(th)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quat_angle(q0: np.ndarray, q1: np.ndarray) -> float:
    """Rotation angle between two orientations (rad)."""
    return float(2 * np.arccos(np.clip(abs(np.dot(q0, q1)), -1.0, 1.0)))


def rotvec_to_quat(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.array([1.0, 0.5 * w[0], 0.5 * w[1], 0.5 * w[2]]) / np.sqrt(1 + 0.25 * th * th)
    a = w / th
    return np.concatenate([[np.cos(th / 2)], np.sin(th / 2) * a])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


class LinearPath:
    """moveL: straight line in position, slerp in orientation, one trapezoid over the effective length."""

    def __init__(self, p0: np.ndarray, q0: np.ndarray, p1: np.ndarray, q1: np.ndarray, speed: float, accel: float):
        self.p0, self.p1 = np.asarray(p0, float), np.asarray(p1, float)
        self.q0 = np.asarray(q0, float)
        self.q1 = np.asarray(q1, float) if np.dot(q0, q1) >= 0 else -np.asarray(q1, float)
        length = max(float(np.linalg.norm(self.p1 - self.p0)), quat_angle(self.q0, self.q1) * ROT_RADIUS)
        self.profile = Trapezoid(length, speed, accel)
        self.duration = self.profile.duration

    def at_u(self, u: float) -> tuple[np.ndarray, np.ndarray]:
        return self.p0 + u * (self.p1 - self.p0), slerp(self.q0, self.q1, u)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        u = self.profile.u(t)
        p, q = self.at_u(u)
        return p, q, u

    def at_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (n, 3), quaternions (n, 4) and fractions (n,) at many times."""
        u = self.profile.u_many(t)
        return self.p0 + u[:, None] * (self.p1 - self.p0), slerp_many(self.q0, self.q1, u), u


class JointPath:
    """moveJ: joints move together on one trapezoid over the largest joint change; the TCP follows FK."""

    def __init__(self, qj0: np.ndarray, qj1: np.ndarray, speed: float, accel: float, fk_tcp):
        self.qj0, self.qj1 = np.asarray(qj0, float), np.asarray(qj1, float)
        self.fk_tcp = fk_tcp  # joints → T_base_tcp
        self.profile = Trapezoid(float(np.max(np.abs(self.qj1 - self.qj0))), speed, accel)
        self.duration = self.profile.duration

    def joints(self, u: float) -> np.ndarray:
        return self.qj0 + u * (self.qj1 - self.qj0)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        u = self.profile.u(t)
        T = self.fk_tcp(self.joints(u))
        return T[:3, 3].copy(), quat_from_R(T[:3, :3]), u

    def at_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = self.profile.u_many(t)
        Ts = [self.fk_tcp(self.joints(x)) for x in u]
        return (np.array([T[:3, 3] for T in Ts]), np.array([quat_from_R(T[:3, :3]) for T in Ts]), u)
