"""``Ensemble``: several trained models answering as one (the mean of their joint angles).

Networks trained from different seeds make partly independent errors; averaging their outputs
q̂ = (1/K) Σ_k q̂_k cancels part of them. Follows the model protocol (``predict``; the members' raw outputs are averaged, then clamped).
"""

from __future__ import annotations

from collections.abc import Iterable

import torch

from torchrc.models.protocol import IKModel, raw_predict
from torchrc.types import TensorLike

__all__ = ["Ensemble"]


class Ensemble:
    """Several models answering as one: the mean of their joint angles.

    Parameters
    ----------
    members : iterable of IKModel
        Models with ``predict(targets, offsets) -> (T, n)``.

    Raises
    ------
    ValueError
        ``members`` is empty.
    """

    def __init__(self, members: Iterable[IKModel]) -> None:
        self.members = list(members)
        if not self.members:
            raise ValueError("an Ensemble needs at least one member model")

    @torch.no_grad()
    def predict(self, targets: TensorLike, offsets: TensorLike, clamp: bool = True
                ) -> torch.Tensor:
        """The mean of the members' raw (unclamped) outputs.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            Tool-tip targets (m).
        offsets : TensorLike, shape (2, 3) or (T, 2, 3)
            Tool offsets (m).
        clamp : bool, default True
            Clamp the mean to the joint limits, by the first member that can
            (``clamp_to_limits``).

        Returns
        -------
        Tensor, shape (T, n)
            Joint angles.
        """
        outs = [torch.as_tensor(raw_predict(m, targets, offsets)) for m in self.members]
        q = torch.stack([o.to(outs[0].dtype) for o in outs]).mean(0)
        if clamp:
            clamper = next((m for m in self.members if hasattr(m, "clamp_to_limits")), None)
            if clamper is not None:
                q = clamper.clamp_to_limits(q)
        return q
