"""Eq. (6): the tool-tip error of joint angles, measured through the robot's forward kinematics."""

from __future__ import annotations

import torch

from torchrc.robot.kinematics import ToolKinematics, real_tensor

__all__ = ["tool_tip_distances", "tool_tip_error"]


def tool_tip_distances(robot: ToolKinematics, q, targets, offsets, clamp: bool = True) -> torch.Tensor:
    """Per-sample, per-hand Euclidean tool-tip errors ``(..., 2)`` in metres.

    q (..., n), targets (..., 2, 3), offsets (..., 2, 3) or (2, 3). With ``clamp`` the joint angles
    are first clamped into the robot's limits (a real robot cannot go beyond them).
    """
    q = real_tensor(q, "q")
    targets = real_tensor(targets, "targets")
    if targets.ndim < 2 or targets.shape[-2:] != (2, 3):
        raise ValueError(f"targets must have shape (..., 2, 3), got {tuple(targets.shape)}")
    if not torch.isfinite(targets).all():
        raise ValueError("targets contains NaN or inf")
    q = q.to(robot.dtype)
    if clamp:
        q = robot.clamp(q)
    e = robot.tool_tips(q, real_tensor(offsets, "offsets").to(robot.dtype))
    return torch.linalg.vector_norm(e - targets.to(e), dim=-1)


def tool_tip_error(robot: ToolKinematics, q, targets, offsets, clamp: bool = True) -> float:
    """Eq. (6): mean over time of ½(‖F_l(q̂) − e_l‖ + ‖F_r(q̂) − e_r‖), in metres.

    q (T, n), targets (T, 2, 3), offsets (T, 2, 3) or (2, 3) -> float. (The paper writes a sum over
    t; its plotted values are per-sample means, which is what this returns.)
    """
    return float(tool_tip_distances(robot, q, targets, offsets, clamp).mean())
