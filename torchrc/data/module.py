"""``PaperData``: the paper's training set as a Lightning ``LightningDataModule``.

Two ways to serve it:

* ``mode="sequence"`` (reservoir networks, online learning): one batch per epoch, the whole
  training sequence as a tuple ``(u (T, 12), d (T, 15))`` in time order (T = 1024: the four
  offsets' recordings concatenated). No batch dimension.
* ``mode="samples"`` (feed-forward baselines such as the MLP): shuffled single samples in batches
  ``(u (b, 12), d (b, 15))``.

Values are served raw (metres, radians), float32. Normalisation is left to the models; the module
exposes the training set's per-column statistics ``input_mean``/``input_std`` (12,) and
``output_mean``/``output_std`` (15,) (population std over all T samples). A column that is
constant in the training data (the left offset, which never changes) gets std 1, so
``(u - mean) / std`` maps it to 0 instead of dividing by 0.
"""

from __future__ import annotations

import lightning as L
import torch
from torch.utils.data import DataLoader, Dataset, TensorDataset

from torchrc.data.groundtruth import TrainingSet, training_set
from torchrc.data.inputs import column_stats

__all__ = ["PaperData", "SequenceDataset"]

_MODES = ("sequence", "samples")


class SequenceDataset(Dataset):
    """A dataset of exactly one item: the whole sequence ``(u, d)``.

    Parameters
    ----------
    u : Tensor, shape (T, 12)
        Network inputs.
    d : Tensor, shape (T, J)
        Joint-angle targets.
    """

    def __init__(self, u: torch.Tensor, d: torch.Tensor) -> None:
        self.u, self.d = u, d

    def __len__(self) -> int:
        return 1

    def __getitem__(self, i):
        if i != 0:
            raise IndexError(i)
        return self.u, self.d


def _as_tuple(item):
    """Collate for the one-item sequence loader: keep ``(u, d)`` a tuple, add no batch dim."""
    return tuple(item)




class PaperData(L.LightningDataModule):
    """The paper's training set (4 offsets x 256 samples) for Lightning trainers.

    Parameters
    ----------
    mode : {"sequence", "samples"}
        ``"sequence"``: one batch ``(u (T, 12), d (T, J))`` per epoch; ``"samples"``: shuffled
        batches ``(u (b, 12), d (b, J))``.
    batch_size : int, default 64
        Samples per batch in ``"samples"`` mode.
    robot : str, default "asimo"
        A shipped robot name (asimo, talos, icub, g1), a robot.yaml, or a URDF path (with the
        ASIMO tip links) for the ground truth; the training set is placed in its workspace and
        d has ``robot.dof`` columns.
    cache_dir : str, optional
        Cache folder (default ``$TORCHRC_CACHE`` or ``~/.cache/torchrc``).
    seed : int, default 0
        Seed of the shuffling in ``"samples"`` mode.
    num_workers : int, default 0
        DataLoader workers (``"samples"`` mode).

    Raises
    ------
    ValueError
        An unknown ``mode`` or a ``batch_size`` that is not a positive int.
    """

    def __init__(self, mode: str = "sequence", batch_size: int = 64, robot: str = "asimo",
                 cache_dir: str | None = None, seed: int = 0, num_workers: int = 0) -> None:
        super().__init__()
        if mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive int, got {batch_size!r}")
        self.mode = mode
        self.batch_size = batch_size
        self.robot_name = robot
        self.cache_dir = cache_dir
        self.seed = seed
        self.num_workers = num_workers
        self.data: TrainingSet | None = None
        self.save_hyperparameters()

    # -------------------------------------------------------------- Lightning hooks
    def prepare_data(self) -> None:
        """Generate the training set into the cache (once, on one process)."""
        self._load()

    def setup(self, stage: str | None = None) -> None:
        if self.data is None:
            self.data = self._load()

    def _load(self) -> TrainingSet:
        from torchrc.robot.description import shipped_robots
        from torchrc.robot.load import load_robot
        from torchrc.robots import KNOWN

        name = str(self.robot_name)
        if name in shipped_robots() or name.lower().endswith((".yaml", ".yml")):
            robot = load_robot(name)
        else:
            lt, rt = KNOWN["asimo"]
            robot = load_robot(self.robot_name, left_tip=lt, right_tip=rt)
        return training_set(robot, cache_dir=self.cache_dir)

    def train_dataloader(self) -> DataLoader:
        self.setup()
        u, d = self.u, self.d
        if self.mode == "sequence":
            return DataLoader(SequenceDataset(u, d), batch_size=None, shuffle=False,
                              collate_fn=_as_tuple)
        g = torch.Generator().manual_seed(self.seed)
        return DataLoader(TensorDataset(u, d), batch_size=self.batch_size, shuffle=True,
                          generator=g, num_workers=self.num_workers)

    # -------------------------------------------------------------- data and statistics
    def _need(self) -> TrainingSet:
        if self.data is None:
            self.setup()
        return self.data

    @property
    def u(self) -> torch.Tensor:
        """Inputs (T, 12) float32."""
        return self._need().u.to(torch.float32)

    @property
    def d(self) -> torch.Tensor:
        """Target joint angles (T, 15) float32."""
        return self._need().d.to(torch.float32)

    @property
    def input_mean(self) -> torch.Tensor:
        """Per-column mean of the training inputs ``u`` (12,)."""
        return self.u.mean(0)

    @property
    def input_std(self) -> torch.Tensor:
        """Per-column standard deviation of the training inputs ``u`` (12,)."""
        return column_stats(self.u)[1]

    @property
    def output_mean(self) -> torch.Tensor:
        """Per-column mean of the training outputs ``d`` (n,)."""
        return self.d.mean(0)

    @property
    def output_std(self) -> torch.Tensor:
        """Per-column standard deviation of the training outputs ``d`` (n,)."""
        return column_stats(self.d)[1]
