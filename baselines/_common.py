"""What the three baselines (MLP, RNN, ESN) share: the Lightning plumbing around ``predict``.

:class:`BaselineIK` is a ``LightningModule`` with the :class:`torchrc.models.CheckpointedModel`
mixin (``torchrc.load_model`` restores any subclass). A subclass implements one method,

    ``predict_u(u (T, 12)) -> q_hat (T, 15)``   raw input sequence in, joint angles out,

and gets from here:

* ``predict(targets, offsets)`` -- the model protocol of :mod:`torchrc.models`: validation through
  :func:`torchrc.data.inputs.as_inputs` (ValueError for bad shapes/NaN), eval mode, no grad, float out;
* per-epoch logging (tags shared with ``torchrc.models.reservoir_ik.ReservoirIK``) of
  ``train/tool_tip_error``: eq. (6) in metres, through the forward kinematics of
  ``torchrc.load_robot(robot)``, of ``predict_u`` on the training set after every epoch, run *segment by
  segment* (a segment = a run of samples with the same tool-tip offsets, i.e. one training offset of
  the 1024-sample sequence), each with the recurrent models' reset/settle protocol -- exactly what
  the sweeps measure on test data; ``train/tool_tip_error/<i>`` per segment; ``train/rms_joint``
  (rad) of the same predictions. The training set is read from the train dataloader's dataset in
  index (= time) order when training starts (``training_data``), so no particular DataModule API
  is assumed and a shuffled "samples" loader gives the same sequence;
* the training-data statistics for normalisation (``copy_statistics``, with
  :func:`torchrc.data.inputs.column_stats`).

``train/loss`` (the objective each model minimises) is logged by the subclasses themselves.
"""

from __future__ import annotations

import lightning as L
import torch

import torchrc
from torchrc.data.inputs import as_inputs, column_stats, offset_segments, split_inputs
from torchrc.models.checkpoint import CheckpointedModel
from torchrc.robot.metrics import tool_tip_distances

__all__ = ["BaselineIK"]

#: Per-segment ``train/tool_tip_error/<i>`` tags are logged for at most this many segments.
MAX_SEGMENT_LOGS = 16


class BaselineIK(CheckpointedModel, L.LightningModule):
    """Base of the baselines. Subclasses implement ``predict_u`` and their training.

    Parameters
    ----------
    robot : str
        Robot name or URDF path for the eq. (6) training tool-tip error (``torchrc.load_robot``).
    """

    def __init__(self, robot: str = "asimo") -> None:
        super().__init__()
        self.robot_name = robot
        self._robot = None
        #: (u (T, 12), d (T, 15)): the training set, read when training starts.
        self.train_data: tuple[torch.Tensor, torch.Tensor] | None = None

    # ------------------------------------------------------------------ protocol
    def predict_u(self, u: torch.Tensor) -> torch.Tensor:
        """u (T, 12) raw inputs -> q_hat (T, 15); no grad needed, the caller sets the mode."""
        raise NotImplementedError

    @torch.no_grad()
    def predict(self, targets, offsets) -> torch.Tensor:
        """The model protocol: targets (T, 2, 3), offsets (T, 2, 3) or (2, 3) -> q_hat (T, 15).

        Any float dtype, tensor or array; the result is a float tensor of the module's dtype, on its
        device, without grad, computed in eval mode (the previous mode is restored).
        """
        u = as_inputs(targets, offsets, dtype=self.dtype, device=self.device)
        was_training = self.training
        self.eval()
        try:
            return self.predict_u(u).detach()
        finally:
            self.train(was_training)

    # ------------------------------------------------------------------ eq. (6) logging
    @property
    def robot(self):
        """The :class:`torchrc.ToolKinematics` used for the tool-tip error (loaded on first use)."""
        if self._robot is None:
            self._robot = torchrc.load_robot(self.robot_name)
        return self._robot

    #: Whether ``predict_u`` also takes a batch of sequences, u (T, B, 12) -> (T, B, 15).
    batched_predict = False

    def predict_segments(self, u: torch.Tensor) -> torch.Tensor:
        """q_hat (T, 15) of ``predict_u`` run separately on every constant-offset segment of u (T, 12).

        With ``batched_predict``, segments of equal length run as one batch (same result, faster).
        """
        segs = offset_segments(u)
        q = torch.empty(u.shape[0], 15, dtype=self.dtype, device=self.device)
        by_len: dict[int, list[slice]] = {}
        for s in segs:
            by_len.setdefault(s.stop - s.start, []).append(s)
        for group in by_len.values():
            if self.batched_predict and len(group) > 1:
                out = self.predict_u(torch.stack([u[s] for s in group], dim=1))  # (L, B, 15)
                for j, s in enumerate(group):
                    q[s] = out[:, j]
            else:
                for s in group:
                    q[s] = self.predict_u(u[s])
        return q

    @torch.no_grad()
    def training_errors(self, u: torch.Tensor, d: torch.Tensor) -> dict[str, float]:
        """What ``predict`` achieves on training data u (T, 12), d (T, 15), run per constant-offset
        segment with the test protocol.

        Returns ``tool_tip_error`` (eq. 6, m), ``tool_tip_error/<i>`` per segment ``i`` and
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
        out = {"tool_tip_error": float(dist.mean()),
               "rms_joint": float((q - d.to(q)).square().mean().sqrt())}
        segs = offset_segments(u)
        if len(segs) <= MAX_SEGMENT_LOGS:
            for i, s in enumerate(segs):
                out[f"tool_tip_error/{i}"] = float(dist[s].mean())
        return out

    def on_train_start(self) -> None:
        """Read the training set once (``train_data``); subclasses extend this to normalise."""
        self.train_data = self.training_data()

    def copy_statistics(self) -> None:
        """Training data statistics into the ``u_mean, u_std, q_mean, q_std`` buffers (the
        normalisation of the MLP and the GRU, stored in their checkpoints)."""
        u, d = self.train_data
        for buf, val in zip((self.u_mean, self.u_std, self.q_mean, self.q_std),
                            (*column_stats(u), *column_stats(d))):
            buf.copy_(val)

    def on_train_epoch_end(self) -> None:
        if self.train_data is None:
            return
        for name, val in self.training_errors(*self.train_data).items():
            self.log(f"train/{name}", val, on_epoch=True, prog_bar=name == "tool_tip_error")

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
        if u.ndim != 2 or u.shape[-1] != 12 or d.ndim != 2 or d.shape[-1] != 15:
            raise ValueError(f"training batches must be (u (.., 12), d (.., 15)), got {tuple(u.shape)}, "
                             f"{tuple(d.shape)}")
        return u.to(self.device, self.dtype), d.to(self.device, self.dtype)


def _check_batch(batch, name: str = "batch") -> tuple[torch.Tensor, torch.Tensor]:
    """A training batch (u (T, 12), d (T, 15)) with finite values."""
    if not isinstance(batch, (tuple, list)) or len(batch) < 2:
        raise ValueError(f"{name} must be (u, d), got {type(batch).__name__}")
    u, d = batch[0], batch[1]
    if u.ndim != 2 or u.shape[-1] != 12 or d.shape != (u.shape[0], 15):
        raise ValueError(f"{name} must be u (T, 12), d (T, 15), got {tuple(u.shape)}, {tuple(d.shape)}")
    if not (torch.isfinite(u).all() and torch.isfinite(d).all()):
        raise ValueError(f"{name} contains NaN or inf")
    return u, d


def exp_decay(lr: float, lr_end: float | None, n: int):
    """LambdaLR factor: exponential decay from ``lr`` (epoch 0) to ``lr_end`` (epoch n - 1)."""
    if lr_end is None or n <= 1:
        return lambda e: 1.0
    if lr <= 0 or lr_end <= 0:
        raise ValueError(f"learning rates must be > 0, got lr={lr}, lr_end={lr_end}")
    g = (lr_end / lr) ** (1.0 / (n - 1))
    return lambda e: g ** min(e, n - 1)
