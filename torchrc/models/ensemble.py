"""``Ensemble``: several trained models answering as one (the mean of their joint angles).

Networks trained from different seeds make partly independent errors; averaging their outputs
q̂ = (1/K) Σ_k q̂_k cancels part of them. Follows the model protocol (``predict``; the members' raw outputs are averaged, then clamped).
"""

from __future__ import annotations

import torch

from torchrc.models.protocol import raw_predict

__all__ = ["Ensemble"]


class Ensemble:
    """members: models with ``predict(targets, offsets) -> (T, n)``; predict -> their mean."""

    def __init__(self, members):
        self.members = list(members)
        if not self.members:
            raise ValueError("an Ensemble needs at least one member model")

    @torch.no_grad()
    def predict(self, targets, offsets, clamp: bool = True) -> torch.Tensor:
        """The mean of the members' raw outputs, clamped to the joint limits (``clamp``) by the first
        member that can (``clamp_to_limits``)."""
        outs = [torch.as_tensor(raw_predict(m, targets, offsets)) for m in self.members]
        q = torch.stack([o.to(outs[0].dtype) for o in outs]).mean(0)
        if clamp:
            clamper = next((m for m in self.members if hasattr(m, "clamp_to_limits")), None)
            if clamper is not None:
                q = clamper.clamp_to_limits(q)
        return q
