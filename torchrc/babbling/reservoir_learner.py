"""The reservoir as a goal-babbling learner: BPDC + IP online on the weighted observation stream.

The inverse estimate is ``g(o, e) = q_home + r(o, e)`` with ``r`` the paper's reservoir network
(eqs. 2-5, Table I) run with the test protocol (``Reservoir.predict``: reset, settle on the first
sample, one step per sample). The rows into the outputs start at zero, so ``g ≡ q_home`` at first:
goal babbling bootstraps from the home posture.

Learning: the reservoir runs *continuously* (never reset) over the observed inputs
``u_t = [o_t, x_t]`` (x_t the tool tips the executed posture really reached) with target
``d_t = q_t - q_home``; after each step BPDC adapts the rows into the outputs with learning rate
``w_t · η_BPDC(n)`` (``w_t`` the efficiency weight, ``torchrc.babbling.weights``) and IP adapts
the reservoir neurons with ``η_IP(n)``; both rates decay exponentially over the planned number of
postures (start/end as in Table I / the default preset). The inputs are encoded like the default
preset (``input_encoding: standard``): centred and scaled to std ``input_gain`` per column, with the
statistics of the *goal* stream (known before any movement; a constant column only centred).
"""

from __future__ import annotations

import torch
from torch import nn

from torchrc import Reservoir
from torchrc.data.inputs import as_inputs
from torchrc.optim import BPDC, IntrinsicPlasticity, decay_gamma
from torchrc.types import TensorLike

__all__ = ["ReservoirLearner"]


class ReservoirLearner(nn.Module):
    """Reservoir inverse estimate + online BPDC/IP learning (see the module docstring).

    Parameters
    ----------
    n_reservoir : int, default 500
        Neurons (``torchrc.Reservoir``).
    seed : int, default 0
        The reservoir's seed.
    settle_steps : int, default 30
        The reservoir's settling steps.
    state_range : float, default 0.1
        The reservoir's initial-state range.
    bpdc_lr : tuple of (float, float), default (0.25, 0.03)
        BPDC's (start, end) exponential learning-rate schedule over the planned postures.
    ip_lr : tuple of (float, float) or None, default (0.025, 1e-4)
        The same for IP; ``None`` disables IP.
    eps : float, default 0.002
        BPDC regulariser (Table I).
    mu : float, default 0.1
        IP target mean (Table I).
    input_gain : float, default 0.1
        Std of each encoded input column.
    n_joints : int, default 15
        Outputs (the robot's joints; 15 for the ASIMO-like robot).
    """

    def __init__(self, n_reservoir: int = 500, seed: int = 0, settle_steps: int = 30,
                 state_range: float = 0.1, bpdc_lr: tuple[float, float] = (0.25, 0.03),
                 ip_lr: tuple[float, float] | None = (0.025, 1e-4), eps: float = 0.002, mu: float = 0.1,
                 input_gain: float = 0.1, n_joints: int = 15) -> None:
        super().__init__()
        if bpdc_lr is None or len(bpdc_lr) != 2:
            raise ValueError(f"bpdc_lr must be (start, end), got {bpdc_lr!r}")
        if ip_lr is not None and len(ip_lr) != 2:
            raise ValueError(f"ip_lr must be (start, end) or None, got {ip_lr!r}")
        if not (0 < input_gain < float("inf")):
            raise ValueError(f"input_gain must be finite and > 0, got {input_gain}")
        self.reservoir = Reservoir.paper(12, n_joints, n_reservoir, seed=seed,
                                         state_range=state_range,
                                         settle_steps=settle_steps)
        with torch.no_grad():
            self.reservoir.weight[:, :n_joints] = 0.0  # outputs start at 0: g = q_home
        self.bpdc_lr, self.ip_lr = tuple(map(float, bpdc_lr)), ip_lr and tuple(map(float, ip_lr))
        self.eps, self.mu, self.input_gain = float(eps), float(mu), float(input_gain)
        self._bpdc = self._ip = None
        self._lr = None

    def set_encoding(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Set the network's input encoding from the goal stream's statistics.

        Parameters
        ----------
        mean, std : Tensor, shape (12,)
            Per-column mean and std of the goal-stream inputs (``encoding_stats``).
        """
        self.reservoir.set_input_encoding(centre=mean, scale=std / self.input_gain)

    def plan(self, total: int) -> None:
        """Set up the optimizers (and their decays) for a run.

        Parameters
        ----------
        total : int
            Learning steps (postures) of the whole run.
        """
        self._bpdc = BPDC(self.reservoir, lr=self.bpdc_lr[0], eps=self.eps)
        self._ip = None if self.ip_lr is None else IntrinsicPlasticity(
            self.reservoir, lr=self.ip_lr[0], mu=self.mu)
        gb = decay_gamma(*self.bpdc_lr, total)
        gi = 1.0 if self.ip_lr is None else decay_gamma(*self.ip_lr, total)
        self._lr = [self.bpdc_lr[0], gb, self.ip_lr[0] if self.ip_lr else 0.0, gi]
        self.reservoir.reset_state(1)

    @property
    def planned(self) -> bool:
        """Whether ``plan`` has run."""
        return self._bpdc is not None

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
        return self.reservoir.predict(targets, offsets)

    @torch.no_grad()
    def learn(self, targets: torch.Tensor, offsets: torch.Tensor, d: torch.Tensor,
              w: torch.Tensor) -> float:
        """One weighted BPDC/IP step per observation, in order.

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
            The mean squared output error before each update.
        """
        if not self.planned:
            raise RuntimeError("call plan(total) before learn()")
        u = as_inputs(targets, offsets, dtype=self.reservoir.dtype)
        d = d.to(self.reservoir.dtype)
        res, bpdc, ip, lr = self.reservoir, self._bpdc, self._ip, self._lr
        gb, gi = bpdc.param_groups[0], ip.param_groups[0] if ip is not None else None
        sq = 0.0
        for t in range(u.shape[0]):
            out = res.step(u[t], target=d[t])
            sq += float((out - d[t]).square().mean())
            wt = float(w[t])
            if wt > 0:
                gb["lr"] = lr[0] * wt
                bpdc.step()
            if ip is not None:
                gi["lr"] = lr[2]
                ip.step()
            lr[0] *= lr[1]
            lr[2] *= lr[3]
        return sq / u.shape[0]
