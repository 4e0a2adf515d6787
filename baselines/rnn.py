"""Recurrent baseline: a gated recurrent unit (GRU) network trained by truncated BPTT.

    h(k+1) = GRU(h(k), (u(k) - u_mean) / u_std)          hidden state h (H,)
    q_hat(k+1) = q_mean + q_std * (W h(k+1) + c)          linear readout, 15 outputs

Why a GRU: the target is a *static* map u -> q that the recurrent net may smooth over time, like the
reservoir does with its attractor dynamics. An Elman net trained by BPTT suffers vanishing/exploding
gradients and needs careful scaling; an LSTM works too but carries a second (cell) state and ~33 %
more weights for no benefit on this small problem. The GRU's gates make it easy to learn "mostly
follow the current input" and train stably with Adam.

Training = truncated BPTT on the training sequence (``PaperData(mode="sequence")``: each batch is
the whole ``(u (T, 12), d (T, 15))``). Every epoch the sequence is chopped into windows of ``window``
samples, starting at a random phase (so window borders move from epoch to epoch; the incomplete
head is dropped), shuffled, and grouped into minibatches of ``batch_windows`` windows; one Adam step
per minibatch (manual optimisation, gradients clipped to norm ``clip``).

Initial state: each window starts from the **same protocol as test time**: zero hidden state
(``reset``), ``settle_steps`` steps on the window's first input (no loss), then one step per sample
with the mean squared error of the normalised joint angles as loss. So the net is trained for the
exact reset/settle protocol of :func:`torchrc.models.run_recurrent` that ``predict`` uses; windows
may cross the border between two training offsets, which teaches it to follow an offset change.
"""

from __future__ import annotations

import torch
from torch import nn

from torchrc.models.base import IKModule, check_batch, check_seed
from torchrc.models.protocol import run_recurrent

__all__ = ["RNNIK"]


class RNNIK(IKModule):
    """GRU inverse kinematics, 12 -> GRU(hidden_size, num_layers) -> 15.

    Parameters
    ----------
    hidden_size : int
        GRU width.
    num_layers : int
        GRU depth.
    window : int
        Truncated-BPTT window length (samples with loss per window).
    batch_windows : int
        Windows per Adam step.
    lr : float
        Adam learning rate at the first epoch.
    lr_end : float or None
        At the last epoch (exponential decay; None: constant).
    clip : float
        Gradient-norm clipping.
    settle_steps : int
        Steps on the first sample after the zero reset, in training windows and in ``predict``.
    robot : str
        Robot for the eq. (6) training tool-tip error.
    seed : int
        Seed of the weight initialisation and of the window phases/shuffling.

    Shapes: ``forward(u (B, L, 12), h0 (num_layers, B, H) or None) -> q_hat (B, L, 15), h (num_layers, B, H)``.

    Defaults are the choice of the training-data hyper-parameter search (``torchrc/configs/rnn.yaml``,
    ``scripts/search_baselines.py rnn``), with ``max_epochs: 150``.
    """

    def __init__(
        self,
        hidden_size: int = 256,
        num_layers: int = 1,
        window: int = 16,
        batch_windows: int = 8,
        lr: float = 1e-2,
        lr_end: float | None = 1e-4,
        clip: float = 1.0,
        settle_steps: int = 30,
        robot: str = "asimo",
        seed: int = 0,
    ) -> None:
        super().__init__(robot)
        for name, val in (("hidden_size", hidden_size), ("num_layers", num_layers), ("window", window),
                          ("batch_windows", batch_windows)):
            if int(val) < 1:
                raise ValueError(f"{name} must be >= 1, got {val}")
        if settle_steps < 0:
            raise ValueError(f"settle_steps must be >= 0, got {settle_steps}")
        seed = check_seed(seed, "seed")
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.settle_steps = int(settle_steps)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.gru = nn.GRU(12, hidden_size, num_layers=num_layers, batch_first=True)
            self.readout = nn.Linear(hidden_size, self.n_joints)
        self._gen = torch.Generator().manual_seed(seed)
        self.register_normalisation()
        self._h: torch.Tensor | None = None

    # ------------------------------------------------------------------ dynamics
    def forward(self, u: torch.Tensor, h0: torch.Tensor | None = None):
        """u (B, L, 12) raw, h0 (num_layers, B, H) or None (zeros) -> q_hat (B, L, 15), h (num_layers, B, H)."""
        y, h = self.gru((u - self.u_mean) / self.u_std, h0)
        return self.q_mean + self.q_std * self.readout(y), h

    def reset(self, batch: int) -> None:
        """Zero hidden state (the test-time reset).

        Parameters
        ----------
        batch : int
            Sequences.
        """
        hp = self.hparams
        self._h = torch.zeros(hp.num_layers, batch, hp.hidden_size, dtype=self.dtype, device=self.device)

    def step(self, u_t: torch.Tensor) -> torch.Tensor:
        """One step; advances the stored hidden state.

        Parameters
        ----------
        u_t : Tensor, shape (B, 12)
            Network inputs.

        Returns
        -------
        Tensor, shape (B, n_joints)
            ``q_hat``.
        """
        q, self._h = self(u_t.unsqueeze(1), self._h)
        return q[:, 0]

    def detach_state(self) -> None:
        """Cut the autograd history of the stored hidden state (truncated BPTT for online use)."""
        if self._h is not None:
            self._h = self._h.detach()

    batched_predict = True
    log_every_epoch = True

    def predict_u(self, u: torch.Tensor) -> torch.Tensor:
        """The test protocol by :func:`torchrc.models.run_recurrent` (zero reset,
        ``settle_steps`` on the first sample, one step per sample).

        Parameters
        ----------
        u : Tensor, shape (T, 12) or (T, B, 12)
            Network inputs.

        Returns
        -------
        Tensor, shape (T, n_joints) or (T, B, n_joints)
            ``q_hat``.
        """
        return run_recurrent(self.reset, self.step, u, self.settle_steps)

    # ------------------------------------------------------------------ training
    def generators(self) -> dict[str, torch.Generator]:
        """The window phase/shuffle generator (saved with checkpoints: exact resume)."""
        return {"windows": self._gen}

    def on_train_start(self) -> None:
        super().on_train_start()
        self.copy_statistics()

    def windows(self, u: torch.Tensor, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Chop a sequence at a random phase into shuffled training windows.

        Parameters
        ----------
        u : Tensor, shape (T, 12)
            Network inputs.
        d : Tensor, shape (T, n_joints)
            Joint-angle targets.

        Returns
        -------
        u, d : Tensor, shape (n, L, 12) and (n, L, n_joints)
            The windows, in the same shuffled order.
        """
        L, T = self.hparams.window, u.shape[0]
        if T < L:
            return u.unsqueeze(0), d.unsqueeze(0)
        phase = int(torch.randint(0, min(L, T - L + 1), (1,), generator=self._gen))
        n = (T - phase) // L
        sl = slice(phase, phase + n * L)
        order = torch.randperm(n, generator=self._gen)
        return u[sl].reshape(n, L, -1)[order], d[sl].reshape(n, L, -1)[order]

    def window_loss(self, u: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """The training loss of a batch of windows: zero state, settle on ``u[:, 0]``, MSE of the
        normalised q over the window.

        Parameters
        ----------
        u : Tensor, shape (B, L, 12)
            Network inputs.
        d : Tensor, shape (B, L, n_joints)
            Joint-angle targets.

        Returns
        -------
        Tensor
            The scalar loss.
        """
        S = self.settle_steps
        x = torch.cat([u[:, :1].expand(-1, S, -1), u], dim=1) if S else u
        q, _ = self(x)
        return (((q[:, S:] - d) / self.q_std) ** 2).mean()

    def training_step(self, batch, batch_idx):
        u, d = check_batch(batch, n_joints=self.n_joints)
        opt = self.optimizers()
        uw, dw = self.windows(u, d)
        B = self.hparams.batch_windows
        total, n = 0.0, 0
        for i in range(0, uw.shape[0], B):
            loss = self.window_loss(uw[i : i + B], dw[i : i + B])
            opt.zero_grad()
            self.manual_backward(loss)
            self.clip_gradients(opt, gradient_clip_val=self.hparams.clip, gradient_clip_algorithm="norm")
            opt.step()
            k = uw[i : i + B].shape[0]
            total, n = total + float(loss.detach()) * k, n + k
        self.log("train/loss", total / n, on_step=False, on_epoch=True, prog_bar=True, batch_size=n)

    def on_train_epoch_end(self) -> None:
        sched = self.lr_schedulers()
        if sched is not None:
            sched.step()
        super().on_train_epoch_end()
