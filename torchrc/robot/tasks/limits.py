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
    """Joint position limits and their avoidance.

    Parameters
    ----------
    lower, upper : Tensor, shape (n,)
        The limits.
    margin : float
        The avoidance zone, a fraction of each range.
    gain : float
        κ, the avoidance gain.
    """

    name = "joint_limits"

    def __init__(self, lower: torch.Tensor, upper: torch.Tensor, margin: float,
                 gain: float) -> None:
        self.lower, self.upper = lower, upper
        self.gain = gain
        self.margin = (margin * (upper - lower)).to(lower.dtype)

    def penetration(self, q: torch.Tensor) -> torch.Tensor:
        """The limit penetration p(q): positive near the lower limit, negative near the upper.

        Parameters
        ----------
        q : Tensor, shape (B, n)
            Joint angles.

        Returns
        -------
        Tensor, shape (B, n)
            p(q).
        """
        lo, hi, m = self.lower, self.upper, self.margin
        return torch.clamp(lo + m - q, min=0) - torch.clamp(q - (hi - m), min=0)

    def outside(self, q: torch.Tensor) -> torch.Tensor:
        """The joints beyond their limits.

        Parameters
        ----------
        q : Tensor, shape (B, n)
            Joint angles.

        Returns
        -------
        Tensor, shape (B, n)
            bool.
        """
        return (q < self.lower) | (q > self.upper)

    def lock(self, q: torch.Tensor, q_new: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """The motion that puts the joints ``out`` exactly onto their limits.

        Parameters
        ----------
        q : Tensor, shape (B, n)
            The current joint angles.
        q_new : Tensor, shape (B, n)
            The proposed joint angles.
        out : Tensor, shape (B, n)
            bool: the joints to lock.

        Returns
        -------
        Tensor, shape (B, n)
            The motion (0 where not ``out``).
        """
        return torch.where(out, torch.clamp(q_new, self.lower, self.upper) - q, torch.zeros_like(q))

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """``q`` clamped into the limits.

        Parameters
        ----------
        q : Tensor, shape (..., n)
            Joint angles.

        Returns
        -------
        Tensor, shape (..., n)
            Clamped.
        """
        return torch.clamp(q, self.lower, self.upper)


class VelocityLimit(Task):
    """Joint speed limits.

    Parameters
    ----------
    max_speed : Tensor, shape (n,)
        Speeds v_j (rad/s; m/s for a prismatic joint).
    dt : float
        Seconds per step.
    """

    name = "velocity_limit"

    def __init__(self, max_speed: torch.Tensor, dt: float) -> None:
        self.max_speed = max_speed
        self.step_limit = max_speed * dt

    def scale(self, dq: torch.Tensor) -> torch.Tensor:
        """Scale a step to the speed limits, keeping its direction.

        Parameters
        ----------
        dq : Tensor, shape (B, n)
            The step.

        Returns
        -------
        Tensor, shape (B, n)
            ``dq / max(1, max_j |dq_j| / (v_j dt))``.
        """
        ratio = (dq.abs() / self.step_limit).amax(-1, keepdim=True)
        return dq / torch.clamp(ratio, min=1.0)
