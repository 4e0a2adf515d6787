"""``ReservoirIK``: the paper's reservoir network trained online (BPDC + IP) under Lightning.

Paper section IV.A: training runs in epochs; each epoch re-initialises the network state randomly,
presents one cycle of the 1024-sample training sequence without learning, then five cycles with
learning (BPDC on the connections into the outputs, IP in the reservoir, after every sample). The
learning rates decay exponentially from their start to their end value (Table I) over the whole
training, i.e. over ``trainer.max_epochs`` epochs.

One Lightning "training step" is one such epoch on the one batch ``(u (T, 12), d (T, 15))`` that
``torchrc.data.PaperData(mode="sequence")`` serves (manual optimisation: the optimizers are the
non-gradient ``BPDC`` and ``IntrinsicPlasticity``; their ``ExponentialLR`` schedules are stepped
after every learning step inside ``torchrc.reservoir.online.run_epoch``).

Logged per epoch: ``train/rms_joint`` (rad, online, before each update) and, every ``eval_every``
epochs and at the end, ``train/tool_tip_error`` (m, eq. 6 through the robot's FK, the test protocol
of ``predict`` run on each training offset's segment) with one ``train/tool_tip_error/<i>`` per
segment.

``input_encoding``: "raw" feeds u in metres, as the paper does; "standard" first maps every input
column to zero mean and a std of ``input_gain`` over the training set, u_enc = input_gain·(u − mean)/std
(stored in the reservoir's encoding buffers, so checkpoints are self-contained; a column constant in
the training data, the left offset, is only centred). The inputs stay the same quantities either
way; the encoding only sets how strongly, and around which point, they drive the reservoir.
"""

from __future__ import annotations

import torch

from torchrc.compat.lightning import attached_trainer
from torchrc.data.inputs import column_stats
from torchrc.models.base import IKModule, check_seed
from torchrc.models.checkpoint import count_optimizer_step
from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.online import make_learners, run_epoch, steps_per_epoch

__all__ = ["ReservoirIK"]

_ENCODINGS = ("raw", "standard")
#: checkpoint entry holding ``ReservoirIK.skill_inputs``
SKILL_KEY = "torchrc_skill_inputs"


class ReservoirIK(IKModule):
    """The reservoir inverse-kinematics model of the paper, trainable with ``lightning.Trainer``.

    Parameters
    ----------
    robot : robot name for the eq. (6) training error (FK).
    n_reservoir : reservoir size (500, Table I).
    seed : network seed (weights and the random epoch resets).
    bpdc_lr, ip_lr : (start, end) exponential schedules (Table I: (0.25, 0.001), (0.025, 1e-4));
        ``None`` disables a rule.
    eps, mu : BPDC regulariser and IP target mean (Table I: 0.002, 0.1).
    learn_cycles, washout_cycles : cycles per epoch with / without learning (paper: 5, 1).
    settle_steps : steps on the first sample before ``predict`` records (test protocol).
    state_range : half-width of the uniform random state at each reset.
    input_encoding : "raw" (paper) or "standard" (see module docstring).
    input_gain : std of each encoded input column with "standard" encoding.
    sparseness, init_range : per-block overrides of Table I (see ``Reservoir``).
    eval_every : epochs between the (cheap) eq. (6) evaluations on the training pattern.
    """

    def __init__(self, robot: str = "asimo", n_reservoir: int = 500, seed: int = 0,
                 bpdc_lr: tuple[float, float] | None = (0.25, 0.001),
                 ip_lr: tuple[float, float] | None = (0.025, 0.0001),
                 eps: float = 0.002, mu: float = 0.1, learn_cycles: int = 5,
                 washout_cycles: int = 1, settle_steps: int = 30, state_range: float = 0.1,
                 input_encoding: str = "raw", input_gain: float = 1.0,
                 sparseness: dict | None = None,
                 init_range: dict | None = None, eval_every: int = 10) -> None:
        super().__init__(robot)
        if input_encoding not in _ENCODINGS:
            raise ValueError(f"input_encoding must be one of {_ENCODINGS}, got {input_encoding!r}")
        if not (input_gain > 0 and input_gain < float("inf")):
            raise ValueError(f"input_gain must be finite and > 0, got {input_gain}")
        if eval_every < 1:
            raise ValueError(f"eval_every must be >= 1, got {eval_every}")
        seed = check_seed(seed, "seed")
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.reservoir = Reservoir.paper(12, self.n_joints, n_reservoir, sparseness=sparseness,
                                   init_range=init_range, seed=seed, state_range=state_range,
                                   settle_steps=settle_steps)
        self._encoding_set = input_encoding == "raw"
        #: the training inputs u (T, 12) (float64, CPU), kept with the checkpoint: the skill the
        #: online adaptation protects (``torchrc.hybrid.adapter_for``); None before training
        self.skill_inputs: torch.Tensor | None = None

    # ------------------------------------------------------------------ protocol
    def predict_u(self, u: torch.Tensor) -> torch.Tensor:
        """The reservoir's answer for raw inputs: reset, settle, one step per sample.

        Parameters
        ----------
        u : torch.Tensor, shape (T, 12)
            Raw inputs, as ``predict`` builds them.

        Returns
        -------
        torch.Tensor, shape (T, n)
            ``q̂`` (``Reservoir.predict_sequence``).
        """
        return self.reservoir.predict_sequence(u)

    def forward(self, u_seq: torch.Tensor) -> torch.Tensor:
        return self.reservoir(u_seq)

    # ------------------------------------------------------------------ checkpoint
    def on_save_checkpoint(self, checkpoint: dict) -> None:
        if self.skill_inputs is not None:   # before super(): the file digest covers it too
            checkpoint[SKILL_KEY] = self.skill_inputs
        super().on_save_checkpoint(checkpoint)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        super().on_load_checkpoint(checkpoint)
        u = checkpoint.get(SKILL_KEY)
        if isinstance(u, torch.Tensor) and u.ndim == 2 and u.shape[-1] == 12 \
                and torch.isfinite(u).all():
            self.skill_inputs = u.to("cpu", torch.float64)

    # ------------------------------------------------------------------ training
    def configure_optimizers(self):
        epochs = self.trainer.max_epochs if attached_trainer(self) is not None else 1
        if epochs is None or epochs < 1:
            raise ValueError("ReservoirIK needs trainer.max_epochs >= 1 (the lr schedule spans it)")
        T = self._sequence_length()
        bpdc, ip, schedulers = make_learners(
            self.reservoir, epochs * steps_per_epoch(T, self.hparams.learn_cycles),
            bpdc_lr=self.hparams.bpdc_lr, ip_lr=self.hparams.ip_lr, eps=self.hparams.eps,
            mu=self.hparams.mu)
        self._learners = (bpdc, ip)
        optimizers = [o for o in (bpdc, ip) if o is not None]
        if not optimizers:
            raise ValueError("both bpdc_lr and ip_lr are None: nothing to train")
        return optimizers, schedulers

    def _sequence_length(self) -> int:
        dm = getattr(self.trainer, "datamodule", None) if attached_trainer(self) is not None else None
        if dm is not None and hasattr(dm, "u"):
            return int(dm.u.shape[0])
        return 1024

    def _set_encoding(self, u: torch.Tensor) -> None:
        mean, std = column_stats(u)
        self.reservoir.set_input_encoding(centre=mean, scale=std / self.hparams.input_gain)
        self._encoding_set = True

    def training_step(self, batch, batch_idx):
        u, d = batch
        if u.ndim != 2 or u.shape[-1] != 12 or d.shape != (u.shape[0], self.n_joints):
            raise ValueError(f"ReservoirIK trains on one sequence (u (T,12), d (T,{self.n_joints})); got "
                             f"{tuple(u.shape)}, {tuple(d.shape)} (use PaperData(mode='sequence'))")
        if not self._encoding_set:
            self._set_encoding(u)
        if self.skill_inputs is None:
            self.skill_inputs = u.detach().to("cpu", torch.float64).clone()
        bpdc, ip = self._learners
        scheds = self.lr_schedulers() or []
        scheds = scheds if isinstance(scheds, list) else [scheds]
        rms = run_epoch(self.reservoir, u, d, bpdc, ip, scheds,
                        learn_cycles=self.hparams.learn_cycles,
                        washout_cycles=self.hparams.washout_cycles)
        count_optimizer_step(self)  # one epoch = one (non-gradient) optimisation step
        rms_learn = rms[self.hparams.washout_cycles:].mean()
        if not torch.isfinite(rms_learn):
            raise FloatingPointError(f"training diverged at epoch {self.current_epoch}: RMS {rms_learn}")
        self.log("train/rms_joint", rms_learn, on_step=False, on_epoch=True, prog_bar=True)
        last = self.current_epoch + 1 == self.trainer.max_epochs
        if (self.current_epoch + 1) % self.hparams.eval_every == 0 or last:
            errors = self.segment_errors(u)  # eq. (6) per training offset, the test protocol
            self.log_segment_errors(errors)
        return None
