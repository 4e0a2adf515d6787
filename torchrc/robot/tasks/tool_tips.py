"""The tool-tip task: both tool tips on their targets (a 6-D position task, eq. 1).

With x = F^e(q, d) the two tool tips (B, 2, 3) and x_d the targets::

    err = x_d - x                        (B, 6)  rows [left x y z, right x y z]
    λ²  = λ₀² + c_e · |err|²             Levenberg-Marquardt damping [Sugihara]
    dq_t = W⁻¹Jᵀ (J W⁻¹Jᵀ + λ² I)⁻¹ err  damped, weighted pseudo-inverse step

The error-dependent damping keeps far (unreachable) targets from producing wild steps; near the
solution λ → λ₀ and the convergence is quadratic. The feedback gain is 1 per substep (a full,
damped Gauss-Newton step toward the substep's target).

[Sugihara] T. Sugihara, "Solvability-unconcerned inverse kinematics by the Levenberg-Marquardt
method", IEEE T-RO 27(5), 2011.
"""

from __future__ import annotations

import torch

from torchrc.robot.tasks.base import Task

__all__ = ["ToolTipTask"]


class ToolTipTask(Task):
    """The error and the damping λ² of the two tool tips.

    Parameters
    ----------
    damping : float
        λ₀ (m).
    error_damping : float
        c_e.
    """

    name = "tool_tips"

    def __init__(self, damping: float, error_damping: float) -> None:
        self.damping = damping
        self.error_damping = error_damping

    def error(self, tips: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """The tool-tip error.

        Parameters
        ----------
        tips : Tensor, shape (B, 2, 3)
            Tool tips x (m).
        targets : Tensor, shape (B, 2, 3)
            Targets x_d (m).

        Returns
        -------
        Tensor, shape (B, 6)
            ``err = x_d - x``.
        """
        return (targets - tips).reshape(tips.shape[0], 6)

    def damping_sq(self, err2: torch.Tensor) -> torch.Tensor:
        """The error-dependent damping.

        Parameters
        ----------
        err2 : Tensor, shape (B,)
            ``|err|²``.

        Returns
        -------
        Tensor, shape (B,)
            ``λ² = λ₀² + c_e·|err|²``.
        """
        return self.damping ** 2 + self.error_damping * err2

    def __repr__(self) -> str:
        return f"ToolTipTask(damping={self.damping}, error_damping={self.error_damping})"
