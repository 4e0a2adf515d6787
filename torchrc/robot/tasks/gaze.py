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
    """Gaze: a pan joint that turns the head towards the targets' midpoint.

    Parameters
    ----------
    joint : str
        The pan joint's name.
    index : int
        Its index among the active joints.
    parent : int
        Its parent frame in the tree's level order.
    offset : Tensor, shape (3,)
        Its origin in that frame (m).
    step_limit : float
        The largest pan change per step (rad).
    """

    name = "gaze"

    def __init__(self, joint: str, index: int, parent: int, offset: torch.Tensor,
                 step_limit: float) -> None:
        self.joint, self.index, self.parent = joint, index, parent
        self.offset = offset
        self.step_limit = step_limit

    @staticmethod
    def angle(R_torso: torch.Tensor, p_head: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """The pan that looks at the targets' midpoint.

        Parameters
        ----------
        R_torso : Tensor, shape (B, 3, 3)
            The parent frame's rotation.
        p_head : Tensor, shape (B, 3)
            The head's position (m).
        targets : Tensor, shape (B, 2, 3)
            Targets (m).

        Returns
        -------
        Tensor, shape (B,)
            Pan angles (rad).
        """
        m = targets.mean(-2)
        v = (R_torso.transpose(-1, -2) @ (m - p_head).unsqueeze(-1)).squeeze(-1)
        return torch.atan2(v[..., 1], v[..., 0])

    def pan(self, frames: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """The wanted pan for the tree's frames.

        Parameters
        ----------
        frames : Tensor, shape (F, B, 4, 4)
            The tree's frames.
        targets : Tensor, shape (B, 2, 3)
            Targets (m).

        Returns
        -------
        Tensor, shape (B,)
            Pan angles (rad).
        """
        Rp, pp = frames[self.parent, :, :3, :3], frames[self.parent, :, :3, 3]
        return self.angle(Rp, pp + Rp @ self.offset, targets)

    def __repr__(self) -> str:
        return f"GazeTask(joint={self.joint!r})"
