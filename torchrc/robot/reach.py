"""Which joint limits bind: the diagnosis behind an unreachable target.

A target the controller cannot reach is nearly always one that a joint limit stops: the arm is
stretched to its limit, or a shoulder or elbow sits at the end of its range. ``binding_limits``
names those joints for a set of postures, so an error can say *which* joint to free, or which way
to move a workspace.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["binding_limits", "describe_binding"]


def binding_limits(robot: ToolKinematics, q: torch.Tensor, frac: float = 0.01,
                   hand: int | None = None) -> list[tuple[str, str, float, float]]:
    """Joints within ``frac`` of their range from a limit in any of the postures.

    A joint counts as at its limit when ``q <= lower + frac·(upper − lower)`` (or the same at
    the upper end).

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    q : Tensor, shape (..., n)
        Postures.
    frac : float, default 0.01
        The share of the range that counts as at the limit.
    hand : int, optional
        0 (left) or 1 (right): only the joints that move that hand's tool tip.

    Returns
    -------
    list of (str, str, float, float)
        ``(joint, "lower" | "upper", limit, share)``, ``share`` the fraction of the postures at
        that limit, most frequent first.
    """
    q = torch.as_tensor(q, dtype=torch.float64).reshape(-1, robot.dof)
    lo, hi = robot.lower.to(torch.float64).cpu(), robot.upper.to(torch.float64).cpu()
    tol = frac * (hi - lo)
    moves = (robot.tree.tip_mask[hand].cpu() > 0 if hand is not None
             else torch.ones(robot.dof, dtype=torch.bool))
    out = []
    for side, at, lim in (("lower", q.cpu() <= lo + tol, lo), ("upper", q.cpu() >= hi - tol, hi)):
        share = at.to(torch.float64).mean(0) * moves
        for j in torch.nonzero(share > 0).flatten().tolist():
            out.append((robot.joint_names[j], side, float(lim[j]), float(share[j])))
    return sorted(out, key=lambda t: -t[3])


def describe_binding(binding: list[tuple[str, str, float, float]]) -> str:
    """One phrase for ``binding_limits``' answer.

    Parameters
    ----------
    binding : list of (str, str, float, float)
        As ``binding_limits`` returns.

    Returns
    -------
    str
        E.g. ``"LElbowYaw at its upper limit 2.086 (40% of samples)"``.
    """
    if not binding:
        return "no joint at a limit (the target is beyond the arm's reach)"
    return ", ".join(f"{j} at its {side} limit {lim:.3f} ({share:.0%} of samples)"
                     for j, side, lim, share in binding)
