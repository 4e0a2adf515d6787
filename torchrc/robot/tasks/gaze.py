"""The gaze task: the head pan looks at the midpoint of the two targets.

The head pan is not task-relevant (zero Jacobian column) and is excluded from the tool-tip task.
With m the midpoint of the two *targets*, R, p the pan joint's parent frame orientation and the
pan joint's origin (world), and v = Rᵀ (m - p) the midpoint in that frame::

    pan = atan2(v_y, v_x)                clamped to the joint's limits, rate-limited

so the pan is a smooth function of targets and hip posture.
"""

from __future__ import annotations

import torch

from torchrc.robot.tasks.base import Task

__all__ = ["GazeTask"]


class GazeTask(Task):
    """Gaze of joint ``index`` (its parent frame ``parent`` in the tree's level order, its origin
    ``offset`` (3,) in that frame); ``step_limit`` the largest pan change per step."""

    name = "gaze"

    def __init__(self, joint: str, index: int, parent: int, offset: torch.Tensor,
                 step_limit: float):
        self.joint, self.index, self.parent = joint, index, parent
        self.offset = offset
        self.step_limit = step_limit

    @staticmethod
    def angle(R_torso: torch.Tensor, p_head: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """Pan (B,) looking at the targets' midpoint; R_torso (B, 3, 3), p_head (B, 3),
        targets (B, 2, 3)."""
        m = targets.mean(-2)
        v = (R_torso.transpose(-1, -2) @ (m - p_head).unsqueeze(-1)).squeeze(-1)
        return torch.atan2(v[..., 1], v[..., 0])

    def pan(self, frames: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """frames (F, B, 4, 4) of the tree, targets (B, 2, 3) -> the wanted pan (B,)."""
        Rp, pp = frames[self.parent, :, :3, :3], frames[self.parent, :, :3, 3]
        return self.angle(Rp, pp + Rp @ self.offset, targets)

    def __repr__(self) -> str:
        return f"GazeTask(joint={self.joint!r})"
