"""The model protocol: what every trained inverse-kinematics model (reservoir, ESN, MLP, RNN) offers.

Every model implements ``predict(targets, offsets) -> q_hat``::

    targets  (T, 2, 3)            tool-tip targets [left, right], metres, world frame
    offsets  (T, 2, 3) or (2, 3)  tool-tip offsets in the wrist frames W
    q_hat    (T, 15)              joint angles in ``robot.joint_names`` order

``predict`` clamps the joint angles to the robot's limits; ``predict(..., clamp=False)`` returns the
raw output (``raw_predict`` asks any model for it, falling back to ``predict`` for a model
without the option). The input layout is ``torchrc.data.inputs.as_inputs``. Recurrent models follow one protocol
(``run_recurrent``): reset the state, settle ``settle_steps`` steps on the first sample, then
take one step per sample.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import torch

__all__ = ["IKModel", "raw_predict", "run_recurrent"]


@runtime_checkable
class IKModel(Protocol):
    """Anything with ``predict(targets, offsets) -> (T, 15)``."""

    def predict(self, targets: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        """Joint angles for tool-tip targets and tool offsets.

        Parameters
        ----------
        targets : torch.Tensor, shape (T, 2, 3)
            Tool-tip targets (m).
        offsets : torch.Tensor, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).

        Returns
        -------
        torch.Tensor, shape (T, n)
            The joint angles.
        """
        ...


def raw_predict(model: IKModel, targets: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """The model's unclamped output: ``predict(..., clamp=False)`` where the model offers it.

    Parameters
    ----------
    model : IKModel
        Any model with ``predict``.
    targets : torch.Tensor, shape (T, 2, 3)
        Tool-tip targets (m).
    offsets : torch.Tensor, shape (T, 2, 3) or (2, 3)
        Tool offsets (m).

    Returns
    -------
    torch.Tensor, shape (T, n)
        The joint angles, unclamped.
    """
    try:
        params = inspect.signature(model.predict).parameters
    except (TypeError, ValueError):
        params = {}
    if "clamp" in params:
        return model.predict(targets, offsets, clamp=False)
    return model.predict(targets, offsets)


def run_recurrent(
    reset: Callable[[int], None],
    step: Callable[[torch.Tensor], torch.Tensor],
    u: torch.Tensor,
    settle_steps: int,
) -> torch.Tensor:
    """The recurrent test protocol shared by every recurrent model.

    ``reset(B)`` re-initialises the state, then ``step`` runs ``settle_steps`` times on ``u[0]``
    (outputs discarded) and once per sample.

    Parameters
    ----------
    reset : callable
        ``reset(B)`` re-initialises the state for a batch of B.
    step : callable
        One step: input (B, R) -> output (B, O).
    u : torch.Tensor, shape (T, B, R) or (T, R)
        The input sequence.
    settle_steps : int
        Steps on ``u[0]`` before the first recorded output.

    Returns
    -------
    torch.Tensor, shape (T, B, O) or (T, O)
        The outputs.
    """
    squeeze = u.ndim == 2
    if squeeze:
        u = u.unsqueeze(1)
    if settle_steps < 0:
        raise ValueError(f"settle_steps must be >= 0, got {settle_steps}")
    reset(u.shape[1])
    for _ in range(settle_steps):
        step(u[0])
    out = torch.stack([step(u_t) for u_t in u])
    return out.squeeze(1) if squeeze else out
