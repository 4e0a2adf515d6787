"""The tuning objective's data: held-out validation inside the training distribution.

The training set (4 offsets x 256 samples, :func:`torchrc.data.training_set`) is split per offset
segment: the first ``n - HOLD`` samples of each train, the last ``HOLD`` (12.5 %) are held out.
The score is eq. (6) tool-tip error (m) on the held-out samples, predicted the way the sweeps
predict a new motion: each held-out chunk runs through ``model.predict`` on its own (reset, settle
on its first sample, one step per sample), so a recurrent model's start-up transient counts. The
test sweeps are never touched.
"""

from __future__ import annotations

import lightning as L
import torch
from torch.utils.data import DataLoader, TensorDataset

from torchrc.data.inputs import split_inputs
from torchrc.data.module import SequenceDataset
from torchrc.robot.metrics import tool_tip_distances

__all__ = ["HOLD", "HoldoutData", "holdout_score", "train_index"]

#: held-out samples at the end of every offset's segment (12.5 % of 256)
HOLD = 32


def train_index(total: int, n: int) -> torch.Tensor:
    """Indices of the training part: the first ``n - HOLD`` of every ``n``-sample segment."""
    if n <= HOLD or total % n:
        raise ValueError(f"segments of {n} samples (of {total}) leave nothing to train on "
                         f"with {HOLD} held out")
    return torch.cat([torch.arange(k, k + n - HOLD) for k in range(0, total, n)])


class HoldoutData(L.LightningDataModule):
    """A configured ``PaperData`` minus its held-out tails, served the same way.

    ``mode="sequence"``: one batch ``(u (T', 12), d (T', 15))`` per epoch in time order
    (T' = 4·(n − HOLD)); ``"samples"``: shuffled batches of ``batch_size`` seeded by ``seed``.
    ``u``/``d`` are the training part, ``u_all`` the whole set and ``segment_length`` n.
    """

    def __init__(self, base):
        super().__init__()
        base.setup("fit")
        self.mode, self.batch_size, self.seed = base.mode, base.batch_size, base.seed
        self.u_all, d_all = base.u, base.d
        self.segment_length = int(base.data.segment_length)
        idx = train_index(len(self.u_all), self.segment_length)
        self.u, self.d = self.u_all[idx], d_all[idx]

    def train_dataloader(self) -> DataLoader:
        if self.mode == "sequence":
            return DataLoader(SequenceDataset(self.u, self.d), batch_size=None, shuffle=False,
                              collate_fn=tuple)
        g = torch.Generator().manual_seed(self.seed)
        return DataLoader(TensorDataset(self.u, self.d), batch_size=self.batch_size, shuffle=True,
                          generator=g)


@torch.no_grad()
def holdout_score(model, u: torch.Tensor, n: int) -> float:
    """Mean eq. (6) error (m) over the held-out tails of u (T, 12), each chunk predicted on its own.

    The global torch RNG and the model's train/eval mode are left as they were, so scoring during
    training does not change the training.
    """
    was_training = model.training
    model.eval()
    try:
        with torch.random.fork_rng(devices=[]):
            errs = []
            for k in range(n - HOLD, len(u), n):
                targets, offsets = split_inputs(u[k: k + HOLD])
                q = model.predict(targets, offsets)
                errs.append(tool_tip_distances(model.robot, q, targets, offsets).mean())
    finally:
        model.train(was_training)
    return float(torch.stack(errs).mean())
