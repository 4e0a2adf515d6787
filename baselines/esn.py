"""Echo-state baseline: torchrc's reservoir (Table I) with an offline ridge-regression readout.

The network is exactly :class:`torchrc.reservoir.Reservoir` (eqs. 2-5, Table I connectivity and
init, linear output neurons fed back into the reservoir), with intrinsic plasticity off (gain 1,
bias 0). Only the connections *into* the 15 output neurons are learned -- the ones BPDC adapts
online -- but here in one shot, the classic echo-state way, so the pair tells what BPDC's online
learning costs or gains.

State collection (teacher forcing). The training sequence ``u(t), d(t), t = 0..T-1`` is run once,
with the output neurons' feedback *clamped to the targets*: the presynaptic vector that produces the
output for sample ``t`` is ::

    z(t) = [u_enc(t), d(t-1) + n(t), y_res(t)]                         (P = 12 + 15 + M)
    y_res(t+1) = f(W_res z(t))                                          eqs. (2)-(4), fixed weights

with ``d(-1) := d(0)`` and ``n(t) ~ N(0, feedback_noise^2)`` (teacher-forcing noise: it makes the
readout robust to its own errors once the loop is closed). Like ``predict`` (and
:func:`torchrc.models.run_recurrent`), the run starts from the reservoir's fixed random state of
``predict_seed`` and settles ``settle_steps`` steps on ``u(0)`` (feedback ``d(0)``) before ``z(0)``.

Readout. For every output neuron ``i`` separately, over its *present* connections ``F_i`` (Table I
mask: all 12 inputs, 20 % of the reservoir, no output->output), ridge regression ::

    w_i = argmin_w  sum_t (z_F(t) . w - d_i(t))^2  +  ridge * |w|^2

(``ridge`` is absolute, on the sum over the T samples), solved in float64 and written into
``reservoir.w_out``; absent connections stay exactly zero. ``dense_readout=True`` instead connects
every reservoir neuron to every output (the usual dense ESN readout).

Training = one Lightning epoch with one batch (``PaperData(mode="sequence")``: the whole
``(u (T, 12), d (T, 15))``) that collects the states and solves; ``max_epochs: 1``. Prediction runs
the closed loop (outputs fed back) with :meth:`Reservoir.predict`.
"""

from __future__ import annotations

import torch

from torchrc.data.inputs import column_stats, split_inputs
from torchrc.models.base import IKModule, check_batch, check_seed
from torchrc.models.checkpoint import count_optimizer_step
from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.step import fermi, net_input, presynaptic

__all__ = ["ESNIK"]

_ENCODINGS = ("standard", "identity")


class ESNIK(IKModule):
    """Reservoir (Table I) + ridge-regression readout.

    Parameters
    ----------
    n_reservoir : int
        ``M`` reservoir neurons (Table I network: 500).
    ridge : float
        Ridge penalty (absolute, see module docstring).
    feedback_noise : float
        Std (radians) of the Gaussian noise added to the teacher-forced output feedback.
    input_encoding : str
        ``standard``: the reservoir's fixed input encoding is set to the training inputs' mean and
        std (a constant column keeps scale 1); ``identity``: raw metres, as the reservoir's default.
    dense_readout : bool
        Connect all reservoir neurons to all outputs instead of Table I's 20 %.
    settle_steps : int
        Settle steps on the first sample, in state collection and in ``predict``.
    seed : int
        Seed of the reservoir's weights (``Reservoir.paper(seed=...)``) and of the feedback noise.
    predict_seed : int
        Seed of the fixed random start state (``Reservoir.paper(predict_seed=...)``).
    robot : str
        Robot for the eq. (6) training tool-tip error.

    Attributes
    ----------
    reservoir : Reservoir

    Defaults are the choice of the training-data hyper-parameter search (``torchrc/configs/esn.yaml``,
    ``scripts/search_baselines.py esn``).
    """

    def __init__(
        self,
        n_reservoir: int = 500,
        ridge: float = 1e-5,
        feedback_noise: float = 0.03,
        input_encoding: str = "standard",
        dense_readout: bool = False,
        settle_steps: int = 30,
        seed: int = 0,
        predict_seed: int = 0,
        robot: str = "asimo",
    ) -> None:
        super().__init__(robot)
        if input_encoding not in _ENCODINGS:
            raise ValueError(f"input_encoding must be one of {_ENCODINGS}, got {input_encoding!r}")
        if not ridge >= 0:
            raise ValueError(f"ridge must be >= 0, got {ridge}")
        if not feedback_noise >= 0:
            raise ValueError(f"feedback_noise must be >= 0, got {feedback_noise}")
        seed = check_seed(seed, "seed")
        predict_seed = check_seed(predict_seed, "predict_seed")
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.reservoir = Reservoir.paper(12, self.n_joints, n_reservoir, seed=seed, settle_steps=settle_steps,
                                   predict_seed=predict_seed)
        if dense_readout:
            cols = slice(12 + self.n_joints, None)
            self.reservoir.mask_out[..., cols] = True

    log_every_epoch = True

    # ------------------------------------------------------------------ protocol
    def predict_u(self, u: torch.Tensor) -> torch.Tensor:
        """The reservoir's closed-loop :meth:`Reservoir.predict`.

        Parameters
        ----------
        u : Tensor, shape (T, 12)
            Network inputs.

        Returns
        -------
        Tensor, shape (T, n_joints)
            ``q_hat``.
        """
        targets, offsets = split_inputs(u)
        return self.reservoir.predict(targets, offsets)

    # ------------------------------------------------------------------ readout
    @torch.no_grad()
    def collect_states(self, u: torch.Tensor, d: torch.Tensor,
                       generator: torch.Generator | None = None) -> torch.Tensor:
        """Teacher-forced presynaptic vectors (module docstring).

        Resets the reservoir's running state (as ``Reservoir.reset_state`` does).

        Parameters
        ----------
        u : Tensor, shape (T, 12)
            Network inputs.
        d : Tensor, shape (T, n_joints)
            Joint-angle targets (teacher-forced as the outputs).
        generator : torch.Generator, optional
            For the start state (default: seeded with ``predict_seed``).

        Returns
        -------
        Tensor, shape (T, P)
            ``Z[t] = z(t)`` in the reservoir's dtype, whose readout target is ``d[t]``.
        """
        res = self.reservoir
        u = u.to(res.dtype)
        d = d.to(res.dtype)
        if generator is None:
            generator = torch.Generator().manual_seed(res.predict_seed)
        noise_gen = torch.Generator().manual_seed(self.hparams.seed + 1)
        sigma = self.hparams.feedback_noise
        O = res.n_outputs
        x0 = res.reset_state(1, generator=[generator])[0, 0]  # (N,)
        W, a, b = res.w_res[0], res.gain[0], res.bias[0]
        fb, y = x0[:O], fermi(x0[O:], a, b)
        u_enc = res.encode(u)

        def noisy(q):
            if sigma == 0:
                return q
            return q + sigma * torch.randn(q.shape, generator=noise_gen, dtype=torch.float64).to(q)

        # the reservoir rows of the network's step (eqs. 2-4), outputs clamped to the targets
        for _ in range(res.settle_steps):
            y = fermi(net_input(presynaptic(u_enc[0], fb, y), W), a, b)
            fb = noisy(d[0])
        Z = torch.empty(u.shape[0], res.n_inputs + res.n_neurons, dtype=res.dtype, device=res.device)
        for t in range(u.shape[0]):
            Z[t] = presynaptic(u_enc[t], fb, y)
            y = fermi(net_input(Z[t], W), a, b)
            fb = noisy(d[t])
        return Z

    @torch.no_grad()
    def fit_readout(self, Z: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """Ridge regression per output neuron over its present connections; sets ``reservoir.w_out``.

        Parameters
        ----------
        Z : Tensor, shape (T, P)
            Presynaptic vectors (:meth:`collect_states`).
        d : Tensor, shape (T, O)
            Targets.

        Returns
        -------
        Tensor, shape (O, P)
            ``w_out`` (the float64 solution, also copied into the reservoir).
        """
        res = self.reservoir
        Z = Z.to(torch.float64)
        d = d.to(torch.float64)
        lam = float(self.hparams.ridge)
        w = torch.zeros(res.n_outputs, Z.shape[1], dtype=torch.float64, device=Z.device)
        for i in range(res.n_outputs):
            cols = res.mask_out[0, i].nonzero().flatten()
            A = Z[:, cols]
            if lam > 0:
                w[i, cols] = torch.linalg.solve(A.T @ A + lam * torch.eye(len(cols), dtype=A.dtype), A.T @ d[:, i])
            else:
                w[i, cols] = torch.linalg.lstsq(A, d[:, i : i + 1], driver="gelsd").solution[:, 0]
        res.w_out[0].copy_(w.to(res.dtype))
        return w

    # ------------------------------------------------------------------ training
    def on_train_start(self) -> None:
        super().on_train_start()
        if self.hparams.input_encoding == "standard":
            u, _ = self.train_data
            self.reservoir.set_input_encoding(*column_stats(u))

    def training_step(self, batch, batch_idx):
        u, d = check_batch(batch, n_joints=self.n_joints)
        Z = self.collect_states(u, d)
        w = self.fit_readout(Z, d)
        count_optimizer_step(self)  # the solve is this epoch's one (non-gradient) step
        loss = ((Z.to(torch.float64) @ w.T - d.to(torch.float64)) ** 2).mean()  # teacher-forced, rad^2
        self.log("train/loss", float(loss), on_step=False, on_epoch=True, prog_bar=True, batch_size=u.shape[0])

    def configure_optimizers(self):
        # Nothing is trained by gradient: no optimizer. count_optimizer_step in training_step makes
        # global_step 1, so the default ModelCheckpoint saves the fitted readout.
        return None
