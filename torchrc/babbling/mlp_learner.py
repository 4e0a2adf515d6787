"""An MLP as a goal-babbling learner: Adam on the weighted observations (replay of recent ones).

The inverse estimate is ``g(o, e) = q_home + s ⊙ MLP((u - mean) / std)`` with ``u = [o, e]`` (12),
``s`` (J,) half of each joint's range (J joints, the length of ``out_scale``) and the last layer initialised to zero (``g ≡ q_home`` at
first, like the reservoir learner). After every chunk of executed postures the observations
``(u_t = [o_t, x_t], d_t = q_t - q_home, w_t)`` enter a ring buffer of the last ``buffer``
observations and ``steps`` Adam steps are taken on minibatches of ``batch`` observations drawn
uniformly from it, loss ``Σ w_i ‖(g(u_i) - q_i)/s‖² / Σ w_i``. The learning rate decays
exponentially from ``lr`` to ``lr_end`` over the planned number of postures.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from torchrc.data.inputs import as_inputs
from torchrc.optim import decay_gamma
from torchrc.types import TensorLike

__all__ = ["MLPLearner"]


class MLPLearner(nn.Module):
    """MLP inverse estimate + online weighted Adam (see the module docstring).

    Parameters
    ----------
    out_scale : Tensor, shape (J,)
        ``s``: half of each joint's range.
    hidden : sequence of int, default (256, 256)
        Hidden layer widths (SiLU).
    seed : int, default 0
        Seeds the weights and the replay draws.
    lr : float, default 3e-3
        Adam's first learning rate (> 0).
    lr_end : float, default 3e-4
        Its last: the rate decays exponentially from ``lr`` to ``lr_end`` (> 0).
    batch : int, default 64
        Observations per minibatch.
    steps : int, default 8
        Adam steps per chunk.
    buffer : int, default 20000
        Observations in the replay ring buffer.

    Raises
    ------
    ValueError
        Empty or non-positive widths, non-positive counts or learning rates.
    """

    def __init__(self, out_scale: torch.Tensor, hidden: Sequence[int] = (256, 256), seed: int = 0,
                 lr: float = 3e-3, lr_end: float = 3e-4, batch: int = 64, steps: int = 8,
                 buffer: int = 20000) -> None:
        super().__init__()
        hidden = [int(h) for h in hidden]
        if not hidden or min(hidden) < 1:
            raise ValueError(f"mlp hidden must be a non-empty list of positive widths, got {hidden}")
        for name, v in (("mlp batch", batch), ("mlp steps", steps), ("mlp buffer", buffer)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        if not (lr > 0 and lr_end > 0):
            raise ValueError(f"mlp lr and lr_end must be > 0, got {lr}, {lr_end}")
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            widths = [12, *hidden]
            layers: list[nn.Module] = []
            for a, b in zip(widths[:-1], widths[1:]):
                layers += [nn.Linear(a, b), nn.SiLU()]
            n_out = int(torch.as_tensor(out_scale).numel())
            last = nn.Linear(widths[-1], n_out)
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)
            self.net = nn.Sequential(*layers, last)
        self.register_buffer("u_mean", torch.zeros(12))
        self.register_buffer("u_std", torch.ones(12))
        self.register_buffer("out_scale", torch.as_tensor(out_scale, dtype=torch.float32).clone())
        self.lr, self.lr_end, self.batch, self.steps, self.capacity = lr, lr_end, batch, steps, buffer
        self.gen = torch.Generator().manual_seed(seed + 7919)
        self._opt = None
        self._u = torch.zeros(buffer, 12)
        self._d = torch.zeros(buffer, n_out)
        self._w = torch.zeros(buffer)
        self._n = 0  # observations seen (ring-buffer position = _n % capacity)

    def set_encoding(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Set the network's input encoding from the goal stream's statistics.

        Parameters
        ----------
        mean, std : Tensor, shape (12,)
            Per-column mean and std of the goal-stream inputs (``encoding_stats``).
        """
        self.u_mean.copy_(mean)
        self.u_std.copy_(std)

    def plan(self, total: int) -> None:
        """Set up the optimizer and its learning-rate decay for a run.

        Parameters
        ----------
        total : int
            Learning steps (postures) of the whole run.
        """
        self._opt = torch.optim.Adam(self.net.parameters(), lr=self.lr)
        self._gamma = decay_gamma(self.lr, self.lr_end, total)

    @property
    def planned(self) -> bool:
        """Whether ``plan`` has run."""
        return self._opt is not None

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        """u (..., 12) raw -> r (..., J), the estimate minus q_home."""
        return self.out_scale * self.net((u - self.u_mean) / self.u_std)

    @torch.no_grad()
    def estimate(self, targets: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """The learner's estimate, relative to the home posture.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            Tool-tip targets (m).
        offsets : TensorLike, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).

        Returns
        -------
        Tensor, shape (T, J)
            ``r``, the estimate minus ``q_home``.
        """
        return self(as_inputs(targets, offsets, dtype=self.u_mean.dtype))

    @torch.enable_grad()
    def learn(self, targets: torch.Tensor, offsets: torch.Tensor, d: torch.Tensor,
              w: torch.Tensor) -> float:
        """Add weighted observations to the replay buffer, then take ``steps`` Adam steps.

        Parameters
        ----------
        targets : Tensor, shape (T, 2, 3)
            Observed tool tips x (m), the network's inputs.
        offsets : Tensor, shape (T, 2, 3)
            Tool offsets (m).
        d : Tensor, shape (T, J)
            Target outputs (executed posture minus ``q_home``).
        w : Tensor, shape (T,)
            Goal-babbling weights in [0, 1].

        Returns
        -------
        float
            The steps' mean loss.
        """
        if not self.planned:
            raise RuntimeError("call plan(total) before learn()")
        u = as_inputs(targets, offsets, dtype=torch.float32)
        T = u.shape[0]
        idx = (torch.arange(T) + self._n) % self.capacity
        self._u[idx], self._d[idx], self._w[idx] = u, d.float(), w.float()
        self._n += T
        size = min(self._n, self.capacity)
        group = self._opt.param_groups[0]
        total = 0.0
        for _ in range(self.steps):
            i = torch.randint(size, (self.batch,), generator=self.gen)
            wi = self._w[i]
            if float(wi.sum()) <= 0:
                continue
            err = (self(self._u[i]) - self._d[i]) / self.out_scale
            loss = (wi * err.square().sum(-1)).sum() / wi.sum()
            self._opt.zero_grad(set_to_none=True)
            loss.backward()
            self._opt.step()
            total += float(loss.detach())
        group["lr"] *= self._gamma ** T
        return total / self.steps
