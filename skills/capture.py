"""`capture`: one frame from a named camera, saved as PNG artifacts and put on the blackboard."""

from __future__ import annotations

import numpy as np
import py_trees
from pydantic import BaseModel, ConfigDict, Field

from cell.errors import ConfigError
from skills import keys
from skills.base import Skill
from skills.registry import register


@register("capture")
class Capture(Skill):
    """Grab a frame from ``camera`` and store it: ``rgb`` PNG, and with ``depth`` a 16-bit PNG in millimetres.

    Measures the resolution (``width``, ``height`` in pixels), the frame's cell-clock ``stamp`` (s) and
    whether depth came with it. The frame is also written to the blackboard under `skills.keys.LAST_FRAME`
    (a dict camera name → Frame) for later skills. Fails with ``no_camera`` when the cell has no such camera.
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        camera: str = Field(description="name of a camera under cameras: in the cell config")
        depth: bool = Field(False, description="also store the depth image (16-bit PNG, mm)")

    causes = ("no_camera",)

    def __init__(self, params=None, name=None):
        super().__init__(params, name)
        self.blackboard = self.attach_blackboard_client(name=self.name)
        self.blackboard.register_key(key=keys.LAST_FRAME, access=py_trees.common.Access.WRITE)
        self.blackboard.register_key(key=keys.LAST_FRAME, access=py_trees.common.Access.READ)

    def run(self):
        name = self.params.camera
        try:
            camera = self.cell.camera(name)
        except ConfigError as e:
            self.fail("no_camera", str(e))
        frame = camera.grab()
        self.save_image("rgb", f"{name}.png", frame.rgb)
        if self.params.depth and frame.depth is not None:
            mm = np.nan_to_num(frame.depth * 1000.0, nan=0.0, posinf=0.0, neginf=0.0)
            self.save_image("depth", f"{name}-depth.png", np.clip(mm, 0, 65535).astype(np.uint16))
        self.measure(camera=name, width=frame.width, height=frame.height, stamp=frame.stamp,
                     has_depth=frame.depth is not None)
        frames = dict(self.blackboard.get(keys.LAST_FRAME)) if self.blackboard.exists(keys.LAST_FRAME) else {}
        frames[name] = frame
        self.blackboard.set(keys.LAST_FRAME, frames)
        return
        yield  # a generator; the capture completes within the tick that started it

    def halt(self) -> None:
        pass  # nothing moves
