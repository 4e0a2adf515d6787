"""``IKModule``: the one base class of every inverse-kinematics LightningModule (reservoir, ESN,
MLP, GRU).

A subclass implements one method,

    ``predict_u(u (T, 12)) -> q_hat (T, 15)``   raw input sequence in, joint angles out,

and its training; it gets from here:

* ``predict(targets, offsets)`` -- the model protocol of ``torchrc.models.protocol``: validation
  through ``torchrc.data.inputs.as_inputs`` (ValueError for bad shapes/NaN), eval mode, no grad,
  the joint angles clamped to the robot's limits (``clamp=False`` or ``predict_raw``: the raw
  network output; a ``ClampWarning``, once per model, when clamping moved an angle by more
  than ``CLAMP_WARN_MARGIN``);
* ``robot``: the ``torchrc.ToolKinematics`` of ``hparams.robot`` (loaded on first use);
* ``segment_errors(u, d)`` -- THE eq. (6) evaluator on training data: ``predict_u`` run *segment by
  segment* (a segment = a run of samples with the same tool-tip offsets, one training offset of the
  served sequence), each with the recurrent models' reset/settle protocol -- exactly what the
  sweeps measure on test data -- and ``log_segment_errors`` logging its result under the tags
  ``train/tool_tip_error`` (m), ``train/tool_tip_error/<i>`` per segment (at most
  ``MAX_SEGMENT_LOGS`` segments) and, with ``d``, ``train/rms_joint`` (rad; hip_z in m);
* with ``log_every_epoch`` (the baselines): the training set read once when training starts
  (``training_data``) and ``segment_errors`` logged after every epoch;
* the normalisation buffers ``u_mean, u_std`` (12,), ``q_mean, q_std`` (15,)
  (``register_normalisation``, filled by ``copy_statistics`` with
  ``torchrc.data.inputs.column_stats``, saved in checkpoints);
* ``configure_optimizers``: Adam with ``hparams.lr``, ``hparams.weight_decay`` (default 0) and a
  per-epoch exponential decay to ``hparams.lr_end`` (``decay_factor``);
* exact resume (``Trainer.fit(ckpt_path=...)`` equals the uninterrupted run): checkpoints also hold
  the states of the module's own random generators (``generators()``, e.g. the GRU's window
  phases) and of the train dataloader's shuffling generator, restored when training resumes
  (Lightning restores weights, optimizer and lr-schedule states, not generators).
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

import lightning as L
import torch

from torchrc.compat.lightning import attached_trainer, replay_iterator_seed
from torchrc.data.inputs import as_inputs, column_stats, offset_segments, split_inputs
from torchrc.errors import ClampWarning  # noqa: F401  (defined there; re-exported here)
from torchrc.models.checkpoint import CheckpointedModel, check_device
from torchrc.models.limits import inward_limits
from torchrc.optim.schedule import decay_factor  # one definition (re-exported here)
from torchrc.robot.metrics import tool_tip_distances
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["CLAMP_WARN_MARGIN", "ClampWarning", "IKModule", "MAX_SEGMENT_LOGS", "RNG_KEY",
           "check_batch", "check_seed", "decay_factor"]

#: Clamping a prediction by more than this (rad; m for hip_z) into the joint limits warns (once).
CLAMP_WARN_MARGIN = 0.05


def check_seed(value: object, name: str = "seed") -> int:
    """An integer seed, never silently truncated.

    Parameters
    ----------
    value : object
        The seed to check.
    name : str, default "seed"
        Its name in the error message.

    Returns
    -------
    int
        ``value`` as an int.

    Raises
    ------
    ValueError
        For anything but an integer (1.9, True, "3", ...).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return int(value)

#: Per-segment ``train/tool_tip_error/<i>`` tags are logged for at most this many segments.
MAX_SEGMENT_LOGS = 16
#: Checkpoint entry with the generator states (exact resume).
RNG_KEY = "torchrc_rng"


def _loader_generators(loader) -> list[torch.Generator]:
    """The distinct generators a DataLoader draws from (its own, its sampler's, its batch sampler's)."""
    found: list[torch.Generator] = []
    for obj in (loader, getattr(loader, "sampler", None), getattr(loader, "batch_sampler", None),
                getattr(getattr(loader, "batch_sampler", None), "sampler", None)):
        g = getattr(obj, "generator", None)
        if isinstance(g, torch.Generator) and all(g is not f for f in found):
            found.append(g)
    return found


def check_batch(batch: Sequence[torch.Tensor], name: str = "batch",
                n_joints: int = 15) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """A training batch ``(u, d)``, checked.

    Parameters
    ----------
    batch : sequence of torch.Tensor
        ``(u (T, 12), d (T, n_joints), ...)``.
    name : str, default "batch"
        Its name in error messages.
    n_joints : int, default 15
        The robot's active joints (d's columns).

    Returns
    -------
    tuple of torch.Tensor
        ``u`` (T, 12) and ``d`` (T, n_joints).

    Raises
    ------
    ValueError
        For another structure or shape, or NaN/inf values.
    """
    if not isinstance(batch, (tuple, list)) or len(batch) < 2:
        raise ValueError(f"{name} must be (u, d), got {type(batch).__name__}")
    u, d = batch[0], batch[1]
    if u.ndim != 2 or u.shape[-1] != 12 or d.shape != (u.shape[0], n_joints):
        raise ValueError(f"{name} must be u (T, 12), d (T, {n_joints}), got {tuple(u.shape)}, "
                         f"{tuple(d.shape)} (d's columns: the robot's active joints)")
    if not (torch.isfinite(u).all() and torch.isfinite(d).all()):
        raise ValueError(f"{name} contains NaN or inf")
    return u, d


class IKModule(CheckpointedModel, L.LightningModule):
    """Base of every IK LightningModule; subclasses implement ``predict_u`` and their training.

    Parameters
    ----------
    robot : str
        Robot name or URDF path for the eq. (6) training tool-tip error (``torchrc.load_robot``).
    """

    #: Whether ``predict_u`` also takes a batch of sequences, u (T, B, 12) -> (T, B, 15).
    batched_predict = False
    #: Read the training set when training starts and log ``segment_errors`` after every epoch.
    log_every_epoch = False

    def __init__(self, robot: str = "asimo") -> None:
        super().__init__()
        self.robot_name = robot
        self._robot = None
        #: (u (T, 12), d (T, 15)): the training set, read when training starts (log_every_epoch).
        self.train_data: tuple[torch.Tensor, torch.Tensor] | None = None

    # ------------------------------------------------------------------ devices
    def to(self, *args, **kwargs):
        """``nn.Module.to``; a device this machine lacks (``"cuda"`` without CUDA) -> ValueError."""
        device = kwargs.get("device")
        if device is None and args and not isinstance(args[0], (torch.dtype, torch.Tensor)):
            device = args[0]
        if device is not None:
            check_device(device)
        return super().to(*args, **kwargs)

    def cuda(self, device=None):
        """``nn.Module.cuda``; without CUDA -> ValueError (not torch's bare AssertionError)."""
        check_device("cuda" if device is None or isinstance(device, int) else device)
        return super().cuda(device)

    # ------------------------------------------------------------------ protocol
    @property
    def robot(self) -> ToolKinematics:
        """The ``torchrc.ToolKinematics`` used for the tool-tip error (loaded on first use)."""
        if self._robot is None:
            from torchrc.robot.load import load_robot
            self._robot = load_robot(self.robot_name)
        return self._robot

    @property
    def n_joints(self) -> int:
        """The network's output width: the robot's active joints (15 for the ASIMO-like robot)."""
        return self.robot.dof

    def predict_u(self, u: torch.Tensor) -> torch.Tensor:
        """The network's joint angles for raw inputs (implemented by each model).

        Parameters
        ----------
        u : torch.Tensor, shape (T, 12)
            Raw inputs (``torchrc.data.inputs.as_inputs``: targets and offsets); with
            ``batched_predict`` also (T, B, 12).

        Returns
        -------
        torch.Tensor, shape (T, n)
            ``q̂``; no grad needed, the caller sets the mode.
        """
        raise NotImplementedError

    @torch.no_grad()
    def predict(self, targets: TensorLike, offsets: TensorLike, clamp: bool = True) -> torch.Tensor:
        """The model protocol: joint angles for tool-tip targets and tool offsets.

        Computed in eval mode (the previous mode is restored), without grad.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            [left, right] tool-tip targets (m); any float dtype, tensor or array.
        offsets : TensorLike, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).
        clamp : bool, default True
            Clamp the joint angles to ``robot.lower, robot.upper`` (a real robot cannot go
            beyond them); False returns the raw network output.

        Returns
        -------
        torch.Tensor, shape (T, n)
            ``q̂``, a float tensor of the module's dtype, on its device.
        """
        u = as_inputs(targets, offsets, dtype=self.dtype, device=self.device)
        if not self.training:
            q = self.predict_u(u).detach()
        else:
            self.eval()
            try:
                q = self.predict_u(u).detach()
            finally:
                self.train(True)
        return self.clamp_to_limits(q) if clamp else q

    def predict_raw(self, targets: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """``predict`` without clamping to the joint limits: the network's own output.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            Tool-tip targets (m).
        offsets : TensorLike, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).

        Returns
        -------
        torch.Tensor, shape (T, n)
            ``q̂``.
        """
        return self.predict(targets, offsets, clamp=False)

    def clamp_to_limits(self, q: torch.Tensor) -> torch.Tensor:
        """Joint angles clamped to the robot's joint limits.

        The limits are rounded inwards in q's dtype (``torchrc.models.limits.inward_limits``:
        a float32 result never lies past the float64 limits). Warns once per model
        (``ClampWarning``) when an angle moved by more than
        ``CLAMP_WARN_MARGIN``.

        Parameters
        ----------
        q : torch.Tensor, shape (..., n)
            Joint angles.

        Returns
        -------
        torch.Tensor, shape (..., n)
            The clamped angles, in q's dtype and device.
        """
        lo, hi = inward_limits(self.robot.lower, self.robot.upper, q.dtype)
        lo, hi = lo.to(q.device), hi.to(q.device)
        out = torch.maximum(torch.minimum(q, hi), lo)
        if q.numel() and not getattr(self, "_clamp_warned", False) \
                and float((q - out).abs().max()) > CLAMP_WARN_MARGIN:
            excess = (q - out).abs().amax(dim=tuple(range(q.ndim - 1)))  # (15,)
            worst = int(excess.argmax())
            if float(excess[worst]) > CLAMP_WARN_MARGIN:
                self._clamp_warned = True
                name = self.robot.joint_names[worst]
                warnings.warn(
                    f"{type(self).__name__}.predict: joint angles outside the robot's limits were "
                    f"clamped, by up to {float(excess[worst]):.3g} at '{name}' (targets far from "
                    "the training data?); predict(..., clamp=False) gives the raw output. "
                    "(Shown once per model.)", ClampWarning, stacklevel=3)
        return out

    # ------------------------------------------------------------------ eq. (6) on training data
    def predict_segments(self, u: torch.Tensor) -> torch.Tensor:
        """``predict_u`` run separately on every constant-offset segment of the inputs.

        With ``batched_predict``, segments of equal length run as one batch (same result, faster).

        Parameters
        ----------
        u : torch.Tensor, shape (T, 12)
            Raw inputs.

        Returns
        -------
        torch.Tensor, shape (T, n)
            ``q̂``.
        """
        segs = offset_segments(u)
        q = None
        by_len: dict[int, list[slice]] = {}
        for s in segs:
            by_len.setdefault(s.stop - s.start, []).append(s)
        for group in by_len.values():
            if self.batched_predict and len(group) > 1:
                out = self.predict_u(torch.stack([u[s] for s in group], dim=1))  # (L, B, 15)
                parts = [(s, out[:, j]) for j, s in enumerate(group)]
            else:
                parts = [(s, self.predict_u(u[s])) for s in group]
            for s, qs in parts:
                if q is None:
                    q = torch.empty(u.shape[0], qs.shape[-1], dtype=qs.dtype, device=qs.device)
                q[s] = qs
        return q

    @torch.no_grad()
    def segment_errors(self, u: torch.Tensor, d: torch.Tensor | None = None) -> dict[str, float]:
        """Eq. (6) on training data, run per constant-offset segment with the test protocol.

        Eval mode; the previous mode is restored.

        Parameters
        ----------
        u : torch.Tensor, shape (T, 12)
            Raw inputs.
        d : torch.Tensor, shape (T, n), optional
            The ground-truth joint angles.

        Returns
        -------
        dict of str to float
            ``tool_tip_error`` (eq. 6 over all samples, m), ``tool_tip_error/<i>`` per segment
            ``i`` (if there are at most ``MAX_SEGMENT_LOGS``) and, given ``d``,
            ``rms_joint`` (RMS joint error over samples and joints, rad; hip_z in m).
        """
        was_training = self.training
        self.eval()
        try:
            q = self.predict_segments(u)
        finally:
            self.train(was_training)
        targets, offsets = split_inputs(u)
        dist = tool_tip_distances(self.robot, q.cpu(), targets.cpu(), offsets.cpu()).mean(-1)  # (T,)
        out = {"tool_tip_error": float(dist.mean())}
        if d is not None:
            out["rms_joint"] = float((q - d.to(q)).square().mean().sqrt())
        segs = offset_segments(u)
        if len(segs) <= MAX_SEGMENT_LOGS:
            for i, s in enumerate(segs):
                out[f"tool_tip_error/{i}"] = float(dist[s].mean())
        return out

    def log_segment_errors(self, errors: dict[str, float]) -> None:
        """Log a ``segment_errors`` result as ``train/<name>`` (epoch values).

        Parameters
        ----------
        errors : dict of str to float
            What ``segment_errors`` returned.
        """
        for name, val in errors.items():
            self.log(f"train/{name}", val, on_step=False, on_epoch=True,
                     prog_bar=name == "tool_tip_error")

    def on_train_start(self) -> None:
        """Restore the dataloader's generators when resuming; with ``log_every_epoch``: read the
        training set once (``train_data``)."""
        self._restore_loader_generators()
        if self.log_every_epoch:
            self.train_data = self.training_data()

    # ------------------------------------------------------------------ exact resume
    def generators(self) -> dict[str, torch.Generator]:
        """The module's own random generators used in training (saved with checkpoints)."""
        return {}

    def _train_loaders(self) -> list:
        trainer = attached_trainer(self)
        loader = trainer.train_dataloader if trainer is not None else None
        if loader is None:
            return []
        if isinstance(loader, dict):
            return list(loader.values())
        return list(loader) if isinstance(loader, (list, tuple)) else [loader]

    def _train_loader_generators(self) -> list[torch.Generator]:
        return [g for loader in self._train_loaders() for g in _loader_generators(loader)]

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint[RNG_KEY] = {
            "module": {k: g.get_state() for k, g in self.generators().items()},
            "loader": [g.get_state() for g in self._train_loader_generators()],
        }
        super().on_save_checkpoint(checkpoint)  # kind, class path, digests (last: covers all)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        rng = checkpoint.get(RNG_KEY) or {}
        for name, g in self.generators().items():
            state = rng.get("module", {}).get(name)
            if state is not None:
                g.set_state(state)
        self._pending_loader_rng = rng.get("loader")

    def _restore_loader_generators(self) -> None:
        states = getattr(self, "_pending_loader_rng", None)
        self._pending_loader_rng = None
        if not states:
            return
        gens = self._train_loader_generators()
        if len(gens) != len(states):
            warnings.warn(f"resuming: the train dataloader has {len(gens)} generator(s), the "
                          f"checkpoint {len(states)}; its shuffling starts afresh", stacklevel=2)
            return
        for g, state in zip(gens, states):
            g.set_state(state)
        # Lightning created this epoch's DataLoader iterator before any hook, drawing its base
        # seed from the fresh state; the uninterrupted run draws it from the restored state
        # (the shuffling permutation itself is drawn when the first batch is fetched).
        for loader in self._train_loaders():
            replay_iterator_seed(loader)

    def on_train_epoch_end(self) -> None:
        if self.log_every_epoch and self.train_data is not None:
            self.log_segment_errors(self.segment_errors(*self.train_data))

    # ------------------------------------------------------------------ normalisation
    def register_normalisation(self) -> None:
        """Buffers ``u_mean, u_std`` (12,) and ``q_mean, q_std`` (15,): identity until
        ``copy_statistics``; saved in checkpoints, so a checkpoint is self-contained."""
        self.register_buffer("u_mean", torch.zeros(12))
        self.register_buffer("u_std", torch.ones(12))
        self.register_buffer("q_mean", torch.zeros(self.n_joints))
        self.register_buffer("q_std", torch.ones(self.n_joints))

    def copy_statistics(self) -> None:
        """Training data statistics (``torchrc.data.inputs.column_stats`` of ``train_data``)
        into the normalisation buffers."""
        u, d = self.train_data
        for buf, val in zip((self.u_mean, self.u_std, self.q_mean, self.q_std),
                            (*column_stats(u), *column_stats(d))):
            buf.copy_(val)

    # ------------------------------------------------------------------ optimisation
    def configure_optimizers(self):
        """Adam (``hparams.lr``, ``hparams.weight_decay``), lr decaying per epoch to ``hparams.lr_end``
        over ``trainer.max_epochs`` epochs (``decay_factor``)."""
        hp = self.hparams
        opt = torch.optim.Adam(self.parameters(), lr=hp.lr, weight_decay=hp.get("weight_decay", 0.0))
        n = self.trainer.max_epochs if self.trainer.max_epochs and self.trainer.max_epochs > 0 else 1
        sched = torch.optim.lr_scheduler.LambdaLR(opt, decay_factor(hp.lr, hp.get("lr_end"), n))
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}

    # ------------------------------------------------------------------ data
    def training_data(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The whole training set u (T, 12), d (T, 15) of the trainer's train dataloader, in time order.

        Time order = the dataset's index order (a shuffling loader is bypassed, so a "samples"
        loader gives the same sequence as a "sequence" one); an iterable dataset is read as served.
        Items may be single samples (u (12,), d (15,)) or sequences (u (T, 12), d (T, 15)).
        """
        loader = self.trainer.train_dataloader
        if loader is None:
            raise ValueError("no train dataloader: fit this model with a DataModule or dataloader")
        ds = getattr(loader, "dataset", None)
        if ds is not None and hasattr(ds, "__getitem__") and hasattr(ds, "__len__"):
            items = [ds[i] for i in range(len(ds))]
        else:
            items = list(loader)
        us = [torch.as_tensor(b[0]) for b in items]
        ds_ = [torch.as_tensor(b[1]) for b in items]
        if us and us[0].ndim == 1:
            u, d = torch.stack(us), torch.stack(ds_)
        else:
            u, d = torch.cat(us), torch.cat(ds_)
        if u.ndim != 2 or u.shape[-1] != 12 or d.ndim != 2 or d.shape[-1] != self.n_joints:
            raise ValueError(f"training batches must be (u (.., 12), d (.., {self.n_joints})), got "
                             f"{tuple(u.shape)}, {tuple(d.shape)}: is the data module's robot the "
                             f"model's ({self.robot_name!r})?")
        return u.to(self.device, self.dtype), d.to(self.device, self.dtype)
