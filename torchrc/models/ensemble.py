"""``Ensemble``: several trained models answering as one (the mean of their joint angles).

Networks trained from different seeds make partly independent errors; averaging their outputs
q̂ = (1/K) Σ_k q̂_k cancels part of them. Follows the model protocol (``predict``).
"""

from __future__ import annotations

import torch

__all__ = ["Ensemble"]


class Ensemble:
    """members: models with ``predict(targets, offsets) -> (T, n)``; predict -> their mean."""

    def __init__(self, members):
        self.members = list(members)
        if not self.members:
            raise ValueError("an Ensemble needs at least one member model")

    @torch.no_grad()
    def predict(self, targets, offsets) -> torch.Tensor:
        outs = [torch.as_tensor(m.predict(targets, offsets)) for m in self.members]
        return torch.stack([o.to(outs[0].dtype) for o in outs]).mean(0)
