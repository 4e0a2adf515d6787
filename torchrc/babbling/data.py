"""``BabblingTicks``: the DataModule of goal babbling -- it serves nothing but the beat.

Goal babbling makes its own data: the goal stream lives in the
``GoalBabbling`` module because the postures it executes depend on
the learner's current inverse estimate. Lightning still wants a train dataloader; this one yields
``chunks_per_epoch`` indices per epoch, and each index is one chunk of babbling (one training
step), so Lightning's progress bar counts chunks and ``max_epochs x chunks_per_epoch x chunk`` is
the number of executed postures.
"""

from __future__ import annotations

import lightning as L
import torch
from torch.utils.data import DataLoader, TensorDataset

__all__ = ["BabblingTicks"]


class BabblingTicks(L.LightningDataModule):
    """``chunks_per_epoch`` dummy batches per epoch (see the module docstring).

    Parameters
    ----------
    chunks_per_epoch : int, default 10
        Batches (babbling chunks) per epoch, >= 1.

    Raises
    ------
    ValueError
        ``chunks_per_epoch`` is not an int >= 1.
    """

    def __init__(self, chunks_per_epoch: int = 10) -> None:
        super().__init__()
        if isinstance(chunks_per_epoch, bool) or not isinstance(chunks_per_epoch, int) \
                or chunks_per_epoch < 1:
            raise ValueError(f"chunks_per_epoch must be a positive int, got {chunks_per_epoch!r}")
        self.chunks_per_epoch = chunks_per_epoch

    def train_dataloader(self) -> DataLoader:
        return DataLoader(TensorDataset(torch.arange(self.chunks_per_epoch)), batch_size=1)
