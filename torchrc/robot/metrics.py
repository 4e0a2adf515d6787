"""Eq. (6): the tool-tip error of joint angles, measured through the robot's forward kinematics."""

from __future__ import annotations

import torch

from torchrc.robot.kinematics import ToolKinematics, real_tensor
from torchrc.types import TensorLike

__all__ = ["tool_tip_distances", "tool_tip_error"]


def tool_tip_distances(robot: ToolKinematics, q: TensorLike, targets: TensorLike,
                       offsets: TensorLike, clamp: bool = True) -> torch.Tensor:  # fmt: skip
    """Per-sample, per-hand Euclidean tool-tip errors, in metres.

    Parameters
    ----------
    robot : ToolKinematics
        The robot whose forward kinematics ``F`` places the tool tips.
    q : TensorLike, shape (..., n)
        Joint angles.
    targets : TensorLike, shape (..., 2, 3)
        Tool-tip targets ``e``, [left, right].
    offsets : TensorLike, shape (..., 2, 3) or (2, 3)
        Tool offsets, [left, right].
    clamp : bool, default True
        Clamp ``q`` into the robot's joint limits first (a real robot cannot go beyond them).

    Returns
    -------
    torch.Tensor, shape (..., 2)
        ``‖F(q) − e‖`` per sample and hand, in the robot's dtype.

    Raises
    ------
    ValueError
        For targets of another shape, or containing NaN or inf.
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


def tool_tip_error(robot: ToolKinematics, q: TensorLike, targets: TensorLike,
                   offsets: TensorLike, clamp: bool = True) -> float:  # fmt: skip
    """Eq. (6): the mean tool-tip error, in metres.

    .. math:: E = \\frac{1}{T} \\sum_t \\tfrac12 \\left(\\lVert F_l(\\hat q_t) - e_{l,t} \\rVert
              + \\lVert F_r(\\hat q_t) - e_{r,t} \\rVert\\right)

    (The paper writes a sum over t; its plotted values are per-sample means, which is what this
    returns.)

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    q : TensorLike, shape (T, n)
        Joint angles ``q̂``.
    targets : TensorLike, shape (T, 2, 3)
        Tool-tip targets, [left, right].
    offsets : TensorLike, shape (T, 2, 3) or (2, 3)
        Tool offsets.
    clamp : bool, default True
        Clamp ``q`` into the joint limits first.

    Returns
    -------
    float
        The mean of ``tool_tip_distances`` over samples and hands.
    """
    return float(tool_tip_distances(robot, q, targets, offsets, clamp).mean())
