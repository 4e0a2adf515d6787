"""Feed-forward baseline: a multilayer perceptron maps u (12) straight to q (15), no state.

    q_hat = q_mean + q_std * MLP((u - u_mean) / u_std)

``u_mean, u_std`` (12,) and ``q_mean, q_std`` (15,) are the training data's statistics, computed
when training starts and stored as buffers, so a checkpoint is self-contained. A constant column
(the left hand's fixed offset) keeps std 1 (:data:`torchrc.data.inputs.STD_FLOOR`).

Trained with Adam on shuffled minibatches of the training samples (``PaperData(mode="samples")``),
loss = mean squared error of the *normalised* joint angles, learning rate decaying exponentially
from ``lr`` to ``lr_end`` over ``max_epochs`` epochs.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from torchrc.models.base import IKModule, check_batch, check_seed

__all__ = ["MLPIK"]

_ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "gelu": nn.GELU, "silu": nn.SiLU}


class MLPIK(IKModule):
    """MLP inverse kinematics, 12 -> hidden -> 15.

    Parameters
    ----------
    hidden : sequence of int
        Widths of the hidden layers.
    activation : str
        One of ``tanh``, ``relu``, ``gelu``, ``silu``.
    lr : float
        Adam learning rate at the first epoch.
    lr_end : float or None
        At the last epoch (exponential decay in between; None: constant).
    weight_decay : float
        Adam L2 penalty.
    robot : str
        Robot for the eq. (6) training tool-tip error.
    seed : int
        Seed of the weight initialisation.

    Shapes: ``forward(u (..., 12)) -> q_hat (..., 15)``.

    Defaults are the choice of the training-data hyper-parameter search (``torchrc/configs/mlp.yaml``,
    ``scripts/search_baselines.py mlp``), with ``max_epochs: 100``.
    """

    def __init__(
        self,
        hidden: Sequence[int] = (256, 256),
        activation: str = "silu",
        lr: float = 3e-3,
        lr_end: float | None = 1e-4,
        weight_decay: float = 0.0,
        robot: str = "asimo",
        seed: int = 0,
    ) -> None:
        super().__init__(robot)
        if activation not in _ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}, got {activation!r}")
        hidden = [int(h) for h in hidden]
        if not hidden or min(hidden) < 1:
            raise ValueError(f"hidden must be a non-empty list of positive widths, got {hidden}")
        seed = check_seed(seed, "seed")
        self.save_hyperparameters()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            widths = [12, *hidden]
            layers: list[nn.Module] = []
            for a, b in zip(widths[:-1], widths[1:]):
                layers += [nn.Linear(a, b), _ACTIVATIONS[activation]()]
            layers.append(nn.Linear(widths[-1], self.n_joints))
            self.net = nn.Sequential(*layers)
        self.register_normalisation()

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        """u (..., 12) raw -> q_hat (..., 15) radians (hip_z in metres)."""
        return self.q_mean + self.q_std * self.net((u - self.u_mean) / self.u_std)

    batched_predict = True
    log_every_epoch = True

    def predict_u(self, u: torch.Tensor) -> torch.Tensor:
        """The network's joint angles.

        Parameters
        ----------
        u : Tensor, shape (..., 12)
            Network inputs.

        Returns
        -------
        Tensor, shape (..., n_joints)
            ``q_hat``.
        """
        return self(u)

    # ------------------------------------------------------------------ training
    def on_train_start(self) -> None:
        super().on_train_start()
        self.copy_statistics()

    def training_step(self, batch, batch_idx):
        u, d = check_batch(batch, n_joints=self.n_joints)
        loss = ((self.net((u - self.u_mean) / self.u_std) - (d - self.q_mean) / self.q_std) ** 2).mean()
        self.log("train/loss", loss, on_step=False, on_epoch=True, prog_bar=True, batch_size=u.shape[0])
        return loss
