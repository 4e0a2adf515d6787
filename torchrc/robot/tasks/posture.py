"""The posture task: redundancy resolved by a pull to the default posture in the null space.

    z_posture = α (q_def - q)            (B, n), α the null-space step per substep

projected by N (``tasks.base``), so it does not disturb the tool tips. The fixed point of the
controller (err = 0, N z = 0) satisfies W (q - q_def) ∈ row(J) (plus the limit term): it is the
posture that minimises the weighted distance ½ (q - q_def)ᵀ W (q - q_def) to the default posture
among those that reach the targets. It does not depend on the history, so ``solve`` and
``track`` agree and the posture is a smooth function of targets and offsets (what a network has
to learn). Stability: inside a limit margin the per-joint iteration is q <- q + α(1+κ)(q* - q),
non-oscillating only for 0 < α(1+κ) <= 1 (``check_alpha``).
"""

from __future__ import annotations

import torch

from torchrc.robot.tasks.base import Task

__all__ = ["PostureTask"]


class PostureTask(Task):
    """The pull ``q_def - q`` to the default posture.

    Parameters
    ----------
    default_posture : Tensor, shape (n,)
        ``q_def``.
    """

    name = "posture"

    def __init__(self, default_posture: torch.Tensor) -> None:
        self.default_posture = default_posture

    def pull(self, q: torch.Tensor) -> torch.Tensor:
        """The pull to the default posture.

        Parameters
        ----------
        q : Tensor, shape (B, n)
            Joint angles.

        Returns
        -------
        Tensor, shape (B, n)
            ``q_def - q``.
        """
        return self.default_posture - q

    @staticmethod
    def check_alpha(alpha: float, limit_gain: float) -> None:
        """Check that 0 < α(1+κ) <= 1 (stable, non-oscillating).

        Parameters
        ----------
        alpha : float
            α, the posture gain.
        limit_gain : float
            κ, the joint-limit gain.

        Raises
        ------
        ValueError
            Otherwise.
        """
        if not 0 < alpha * (1 + limit_gain) <= 1 + 1e-12:
            raise ValueError(
                f"null-space step α = {alpha:g} per substep with limit_gain κ = {limit_gain:g} "
                "must satisfy 0 < α(1+κ) <= 1 (lower nullspace_gain or limit_gain, or raise "
                "substeps)")
