"""`gripper`: open or close the gripper (optionally to a width) and report what it measured."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from skills.base import Skill
from skills.registry import register


@register("gripper")
class GripperSkill(Skill):
    """Open or close the fingers and wait until they stop (at the width or on an object).

    Measures the finger opening (``width_m``) and ``object_detected`` (the move stopped on something).
    With ``expect_object`` set, fails with ``no_object`` (True, nothing held) or ``unexpected_object``
    (False, something is between the fingers); ``timeout`` when the fingers do not stop in time.
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        action: Literal["open", "close"] = Field(description="open or close")
        width: float | None = Field(None, ge=0, description="target opening, m (default: fully open / closed)")
        speed: float = Field(0.05, gt=0, description="finger speed, m/s")
        force: float = Field(20.0, gt=0, description="grip force, N (clamped to the cell's limit)")
        timeout: float = Field(5.0, gt=0, description="cell seconds allowed for the fingers to stop")
        expect_object: bool | None = Field(None, description="check that an object is (True) / is not (False) held")

    causes = ("no_object", "unexpected_object")

    def run(self):
        p = self.params
        gripper = self.cell.gripper
        width = p.width if p.width is not None else (gripper.max_width if p.action == "open" else 0.0)
        self.feedback(f"gripper {p.action} to {width * 1000:.1f} mm")
        gripper.move(width, p.speed, p.force)
        yield
        yield from self.wait_until(gripper.motion_done, p.timeout, what=f"gripper did not stop in {p.timeout:g} s")
        detected = bool(gripper.object_detected())
        self.measure(width_m=float(gripper.width()), target_width_m=width, object_detected=detected)
        if p.expect_object is True and not detected:
            self.fail("no_object", f"fingers closed to {gripper.width() * 1000:.1f} mm without an object")
        if p.expect_object is False and detected:
            self.fail("unexpected_object", f"fingers stopped on an object at {gripper.width() * 1000:.1f} mm")

    def halt(self) -> None:
        # the fingers finishing their move is safe; the arm did not move for this skill
        pass
