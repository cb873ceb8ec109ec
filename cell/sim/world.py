"""The simulated world: MuJoCo model and data, stepping, rendering, and ground truth.

`World` owns the physics. Devices (cell.devices.sim) register controllers that run before every physics
step (the robot's mocap trajectory, the gripper's finger command); only `World.step` advances time, and
only the cell clock calls it (plus the settling at open). Ground truth is collected in `GroundTruth`,
reached by tests, benchmarks and evaluation as ``Cell.truth`` — never by a skill.

Frames: world = robot base frame, metres. Camera images: RGB uint8, depth float32 metres along the optical
axis, segmentation as geom/flex ids turned into named instance masks.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco  # noqa: E402

from cell.errors import ConfigError, DeviceError  # noqa: E402
from cell.sim.parts.gripper import FINGER_GEOMS, HAND_GEOMS, PREFIX as GRIPPER  # noqa: E402
from cell.sim.parts.terminal import body_name as terminal_body  # noqa: E402
from cell.sim.randomize import SceneSample  # noqa: E402
from cell.sim.scene import SceneInfo  # noqa: E402


class World:
    """One MuJoCo world of the simulated cell."""

    def __init__(self, xml: str, info: SceneInfo, sample: SceneSample):
        try:
            self.model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as e:  # a bad sim: block produced an invalid scene
            raise ConfigError(f"sim: the scene does not compile: {str(e).splitlines()[0]}") from None
        self.data = mujoco.MjData(self.model)
        self.info = info
        self.sample = sample
        self.xml = xml
        self.dt = float(self.model.opt.timestep)
        self._controllers: list[Callable] = []
        self._post_tick: list[Callable[[World], None]] = []
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._carry = 0.0
        self._bad_qacc = 0
        m = self.model
        self.hand_body = m.body(GRIPPER + "hand").id
        self.mocap = int(m.body_mocapid[m.body(GRIPPER + "target").id])
        self.finger_geoms = {m.geom(g).id for g in FINGER_GEOMS}
        self._hand_list = np.array(sorted(m.geom(g).id for g in HAND_GEOMS))
        self.finger_qadr = int(m.jnt_qposadr[m.joint(GRIPPER + "jl").id])
        self.finger_dof = int(m.jnt_dofadr[m.joint(GRIPPER + "jl").id])
        self.gripper_act = m.actuator(GRIPPER + "act").id
        self.flex_ids = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_FLEX, name) for name in info.cables}
        self._instance_lut = self._build_instance_lut()
        mujoco.mj_forward(m, self.data)

    # --- time ---------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def add_controller(self, fn: Callable[["World", int], Callable[[int], None] | None]) -> None:
        """``fn(world, n)`` runs at the start of every `step` call that will take ``n`` physics steps; it may
        return ``per_step(k)``, called before mj_step number k (0 … n−1) of that call. Planning a whole tick
        at once keeps Python out of the inner loop (set mocap targets, actuator commands)."""
        self._controllers.append(fn)

    def add_post_step(self, fn: Callable[["World"], None]) -> None:
        """``fn(world)`` runs after each `step` call (once per tick: protective-stop checks)."""
        self._post_tick.append(fn)

    def step(self, duration: float) -> int:
        """Advance physics by ``duration`` seconds (whole steps; the remainder carries over). Returns steps."""
        self._carry += duration
        n = int(np.floor(self._carry / self.dt + 1e-9))
        self._carry -= n * self.dt
        m, d = self.model, self.data
        if n > 0:
            per_step = [cb for cb in (fn(self, n) for fn in self._controllers) if cb is not None]
            for k in range(n):
                for cb in per_step:
                    cb(k)
                mujoco.mj_step(m, d)
        bad = sum(int(d.warning[w].number) for w in (mujoco.mjtWarning.mjWARN_BADQACC,
                                                     mujoco.mjtWarning.mjWARN_BADQVEL,
                                                     mujoco.mjtWarning.mjWARN_BADQPOS))
        if bad > self._bad_qacc or not np.all(np.isfinite(d.qpos)):
            # MuJoCo resets an unstable state silently; a reset world must not pass for a running one
            self._bad_qacc = bad
            raise DeviceError("sim", f"physics became unstable at t = {d.time:.3f} s (MuJoCo reset the state); "
                                     "lower sim.timestep or stiffen the scene settings")
        for fn in self._post_tick:
            fn(self)
        return n

    # --- bodies -------------------------------------------------------------------------------
    def body_T(self, body_id: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[body_id].reshape(3, 3)
        T[:3, 3] = self.data.xpos[body_id]
        return T

    def hand_T(self) -> np.ndarray:
        """Actual TCP pose T_base_tcp (the hand body's frame is the TCP)."""
        return self.body_T(self.hand_body)

    def set_target_quat(self, pos: np.ndarray, quat_wxyz: np.ndarray) -> None:
        self.data.mocap_pos[self.mocap] = pos
        self.data.mocap_quat[self.mocap] = quat_wxyz

    # --- contacts -----------------------------------------------------------------------------
    def _hand_contact_ids(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices of contacts that touch the hand (fingers, palm), and +1/−1: whether the hand's geom is geom2
        (the force on it is then +F)."""
        d = self.data
        if d.ncon == 0:
            return np.zeros(0, int), np.zeros(0)
        geoms = d.contact.geom[: d.ncon]
        as2 = np.isin(geoms[:, 1], self._hand_list)
        idx = np.flatnonzero(as2 | np.isin(geoms[:, 0], self._hand_list))
        return idx, np.where(as2[idx], 1.0, -1.0)

    def hand_wrench(self, point: np.ndarray) -> np.ndarray:
        """External wrench on the gripper (fingers, palm) [Fx, Fy, Fz, Tx, Ty, Tz] (N, N·m, base frame), torque
        about ``point``. Summed from contacts — the stock force sensor does not see flex contacts."""
        w = np.zeros(6)
        idx, sign = self._hand_contact_ids()
        if len(idx) == 0:
            return w
        m, d = self.model, self.data
        f6 = np.zeros(6)
        frames = d.contact.frame[idx].reshape(-1, 3, 3)
        normal_frame = np.empty((len(idx), 3))
        for j, i in enumerate(idx):
            mujoco.mj_contactForce(m, d, int(i), f6)
            normal_frame[j] = f6[:3]
        # force on geom2 in world coordinates: frame rows are the contact axes (normal first)
        forces = np.einsum("nij,ni->nj", frames, normal_frame) * sign[:, None]
        r = d.contact.pos[idx] - point
        w[:3] = forces.sum(axis=0)
        w[3] = float(np.sum(r[:, 1] * forces[:, 2] - r[:, 2] * forces[:, 1]))
        w[4] = float(np.sum(r[:, 2] * forces[:, 0] - r[:, 0] * forces[:, 2]))
        w[5] = float(np.sum(r[:, 0] * forces[:, 1] - r[:, 1] * forces[:, 0]))
        return w

    def finger_contacts(self) -> dict[str, Any]:
        """Which fingers touch which cable, and the squeeze (N) — ground truth of the grasp."""
        d = self.data
        out: dict[str, Any] = {"left": False, "right": False, "cables": set(), "normal_force": 0.0}
        left, right = (self.model.geom(g).id for g in FINGER_GEOMS)
        flex_names = {v: k for k, v in self.flex_ids.items()}
        for i in range(d.ncon):
            c = d.contact[i]
            geoms = (int(c.geom[0]), int(c.geom[1]))
            flexes = (int(c.flex[0]), int(c.flex[1]))
            finger = left if left in geoms else right if right in geoms else None
            other_flex = [f for f in flexes if f >= 0]
            if finger is None or not other_flex:
                continue
            out["left" if finger == left else "right"] = True
            out["cables"].add(flex_names.get(other_flex[0], str(other_flex[0])))
            f6 = np.zeros(6)
            mujoco.mj_contactForce(self.model, d, i, f6)
            out["normal_force"] += abs(f6[0]) / 2
        out["cables"] = sorted(out["cables"])
        return out

    # --- cables -------------------------------------------------------------------------------
    def cable_points(self, cable: str) -> np.ndarray:
        """Vertex positions of a cable (N, 3), clamp → tip, base frame."""
        fid = self.flex_ids[cable]
        adr, num = int(self.model.flex_vertadr[fid]), int(self.model.flex_vertnum[fid])
        return self.data.flexvert_xpos[adr:adr + num].copy()

    # --- terminals ----------------------------------------------------------------------------
    def hole_T(self, terminal: str) -> np.ndarray:
        """T_base_hole of a terminal block (z into the hole, x up)."""
        return self.body_T(self.model.body(terminal_body(terminal)).id)

    def _in_hole(self, terminal: str, points: np.ndarray) -> np.ndarray:
        """Points (N, 3) in the hole frame and whether each lies inside the channel."""
        T = self.hole_T(terminal)
        local = (points - T[:3, 3]) @ T[:3, :3]
        hs = self.sample.settings.terminals[terminal].hole_size / 2
        inside = (np.abs(local[:, 0]) < hs) & (np.abs(local[:, 1]) < hs) & (local[:, 2] > 0)
        return local, inside

    def inserted_depth(self, terminal: str, cable: str | None = None) -> float:
        """How deep a cable's tip is inside the hole (m, along the hole axis); 0 when it is not in it.
        With no cable named, the deepest of all."""
        if cable is None:
            return max(self.inserted_depth(terminal, c) for c in self.info.cables)
        local, inside = self._in_hole(terminal, self.cable_points(cable)[-1:])
        return float(local[0, 2]) if inside[0] else 0.0

    def secure(self, terminal: str, cable: str | None = None) -> bool:
        """Tighten the screw: clamp the cable's vertices inside the hole if its tip is deep enough (with no cable
        named, the one deepest in the hole). Returns whether a wire is now clamped."""
        if cable is None:
            cable = max(self.info.cables, key=lambda c: self.inserted_depth(terminal, c))
        depth = self.inserted_depth(terminal, cable)
        if depth < self.sample.settings.terminals[terminal].secure_depth:
            return False
        pts = self.cable_points(cable)
        n = len(pts)
        clamped = 0
        for k, eq in enumerate(self.info.secure_eqs[(terminal, cable)]):
            local, inside = self._in_hole(terminal, pts[n - 1 - k:n - k])
            if not inside[0]:
                continue
            eid = self.model.equality(eq).id
            self.model.eq_data[eid, 0:3] = 0.0  # at the vertex body's origin
            self.model.eq_data[eid, 3:6] = local[0]  # where it is now, in the block frame
            self.data.eq_active[eid] = 1
            clamped += 1
        return clamped > 0

    def release(self, terminal: str, cable: str | None = None) -> None:
        for c in [cable] if cable else self.info.cables:
            for eq in self.info.secure_eqs[(terminal, c)]:
                self.data.eq_active[self.model.equality(eq).id] = 0

    def is_secured(self, terminal: str, cable: str | None = None) -> bool:
        """Whether the screw clamps the cable (with no cable named: any cable)."""
        return any(self.data.eq_active[self.model.equality(eq).id]
                   for c in ([cable] if cable else self.info.cables)
                   for eq in self.info.secure_eqs[(terminal, c)])

    # --- rendering ----------------------------------------------------------------------------
    def renderer(self, width: int, height: int) -> mujoco.Renderer:
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.model, height=height, width=width)
        return self._renderers[key]

    def render(self, camera: str, width: int, height: int, kind: str = "rgb") -> np.ndarray:
        """``rgb`` (H×W×3 uint8), ``depth`` (H×W float32, metres) or ``seg`` (H×W×2 int32: id, object type)."""
        r = self.renderer(width, height)
        if kind == "depth":
            r.enable_depth_rendering()
        elif kind == "seg":
            r.enable_segmentation_rendering()
        try:
            r.update_scene(self.data, camera=camera)
            out = r.render()
        finally:
            if kind == "depth":
                r.disable_depth_rendering()
            elif kind == "seg":
                r.disable_segmentation_rendering()
        if kind == "depth":
            return out.astype(np.float32)
        return out.copy()

    def _build_instance_lut(self) -> dict[tuple[int, int], str]:
        """(object type, id) of every rendered thing → the instance it belongs to."""
        m = self.model
        lut: dict[tuple[int, int], str] = {}
        geom = int(mujoco.mjtObj.mjOBJ_GEOM)
        for gid in range(m.ngeom):
            name = m.geom(gid).name
            body = m.body(int(m.geom_bodyid[gid])).name
            if name.startswith(GRIPPER) or body.startswith(GRIPPER):
                inst = "gripper"
            elif name.startswith("table"):
                inst = "table"
            elif name.endswith("_holder"):
                inst = "warehouse"
            else:
                inst = next((t for t in self.info.terminals if name.startswith(t + "_")), None) \
                    or next((c for c in self.info.connectors.values() if name.startswith(c + "_")), name)
            lut[(geom, gid)] = inst
        for name, fid in self.flex_ids.items():
            lut[(int(mujoco.mjtObj.mjOBJ_FLEX), fid)] = name
        return lut

    def instance_masks(self, seg: np.ndarray) -> dict[str, np.ndarray]:
        """Segmentation render → {instance name: H×W bool mask}."""
        masks: dict[str, np.ndarray] = {}
        ids, types = seg[..., 0], seg[..., 1]
        for (typ, oid), inst in self._instance_lut.items():
            sel = (types == typ) & (ids == oid)
            if sel.any():
                masks[inst] = masks[inst] | sel if inst in masks else sel
        return masks

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


@dataclass
class TipPose:
    position: np.ndarray  # (3,) base frame, m
    direction: np.ndarray  # (3,) unit vector, base frame, pointing out of the tip


class GroundTruth:
    """What the simulator knows exactly: for tests, benchmarks and evaluation only (``Cell.truth``)."""

    def __init__(self, world: World, cameras: dict[str, Any]):
        self._world = world
        self._cameras = cameras
        self.sampled: dict[str, Any] = dict(world.sample.sampled)

    @property
    def world(self) -> World:
        return self._world

    @property
    def cables(self) -> list[str]:
        return list(self._world.info.cables)

    def centreline(self, cable: str | None = None) -> np.ndarray:
        """Cable centreline points (N, 3), base frame, ordered clamp → tip."""
        return self._world.cable_points(cable or self.cables[0])

    def point_from_tip(self, distance: float, cable: str | None = None) -> np.ndarray:
        """The centreline point (3,), base frame, ``distance`` metres back from the tip along the cable (arc
        length; e.g. where a test grasps the wire)."""
        pts = self.centreline(cable)
        s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
        return np.array([np.interp(s[-1] - distance, s, pts[:, k]) for k in range(3)])

    def tip_pose(self, cable: str | None = None) -> TipPose:
        pts = self.centreline(cable)
        d = pts[-1] - pts[-2]
        return TipPose(position=pts[-1].copy(), direction=d / np.linalg.norm(d))

    def inserted_depth(self, hole: str, cable: str | None = None) -> float:
        return self._world.inserted_depth(_terminal_name(hole), cable)

    def is_secured(self, hole: str, cable: str | None = None) -> bool:
        return self._world.is_secured(_terminal_name(hole), cable)

    def hole_T(self, hole: str) -> np.ndarray:
        return self._world.hole_T(_terminal_name(hole))

    def gripper_contacts(self) -> dict[str, Any]:
        return self._world.finger_contacts()

    def masks(self, camera: str) -> dict[str, np.ndarray]:
        """Per-instance masks for a camera, rendered now through segmentation at the camera's resolution."""
        cam = self._cameras[camera]
        seg = self._world.render(camera, cam.width, cam.height, kind="seg")
        return self._world.instance_masks(seg)

    def connector_T(self, cable: str | None = None) -> np.ndarray | None:
        name = self._world.info.connectors.get(cable or self.cables[0])
        if name is None:
            return None
        return self._world.body_T(self._world.model.body(name).id)


def _terminal_name(hole: str) -> str:
    """'terminal_1' and 'hole_terminal_1' both name the terminal block terminal_1."""
    return hole[5:] if hole.startswith("hole_") else hole
