"""Joint limits: position (avoidance margin, locking, clamping) and velocity (step scaling).

Position limits [lo, hi] with a margin m = ``margin`` · (hi - lo) per joint::

    p(q) = max(lo + m - q, 0) - max(q - (hi - m), 0)        signed penetration (B, n)
    z_limits = α κ p(q)                                     stiff, C¹ avoidance in the null space

Hard limits: a joint whose step would leave its range is moved exactly onto the limit and locked
for that step (its column is dropped and its motion compensated by the others); finally q is
clamped, so joints never leave their limits.

Velocity limits v (n,) (the robot's ``velocity_limit`` times ``speed_scale``): a step dq over a
substep of length dt is scaled uniformly (direction kept) so that |dq_j| <= v_j dt for all j.
"""

from __future__ import annotations

import torch

from torchrc.robot.tasks.base import Task

__all__ = ["JointLimits", "VelocityLimit"]


class JointLimits(Task):
    """Position limits ``lower``/``upper`` (n,), avoidance ``margin`` (fraction), gain κ."""

    name = "joint_limits"

    def __init__(self, lower: torch.Tensor, upper: torch.Tensor, margin: float, gain: float):
        self.lower, self.upper = lower, upper
        self.gain = gain
        self.margin = (margin * (upper - lower)).to(lower.dtype)

    def penetration(self, q: torch.Tensor) -> torch.Tensor:
        """q (B, n) -> p(q) (B, n): positive near the lower limit, negative near the upper."""
        lo, hi, m = self.lower, self.upper, self.margin
        return torch.clamp(lo + m - q, min=0) - torch.clamp(q - (hi - m), min=0)

    def outside(self, q: torch.Tensor) -> torch.Tensor:
        """Bool (B, n): joints of q beyond their limits."""
        return (q < self.lower) | (q > self.upper)

    def lock(self, q: torch.Tensor, q_new: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """The motion (B, n) that puts the joints ``out`` exactly onto their limits (0 elsewhere)."""
        return torch.where(out, torch.clamp(q_new, self.lower, self.upper) - q, torch.zeros_like(q))

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        return torch.clamp(q, self.lower, self.upper)


class VelocityLimit(Task):
    """Joint speeds: ``max_speed`` (n,) in rad/s (m/s), steps of ``dt`` seconds."""

    name = "velocity_limit"

    def __init__(self, max_speed: torch.Tensor, dt: float):
        self.max_speed = max_speed
        self.step_limit = max_speed * dt

    def scale(self, dq: torch.Tensor) -> torch.Tensor:
        """dq (B, n) -> dq / max(1, max_j |dq_j| / (v_j dt)) (direction kept)."""
        ratio = (dq.abs() / self.step_limit).amax(-1, keepdim=True)
        return dq / torch.clamp(ratio, min=1.0)
