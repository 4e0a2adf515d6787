"""The model protocol: what every trained inverse-kinematics model (reservoir, ESN, MLP, RNN) offers.

Every model implements ``predict(targets, offsets) -> q_hat``::

    targets  (T, 2, 3)            tool-tip targets [left, right], metres, world frame
    offsets  (T, 2, 3) or (2, 3)  tool-tip offsets in the wrist frames W
    q_hat    (T, 15)              joint angles in ``robot.joint_names`` order

The network input at time t is ``u(t) = [o_left, o_right, e_left, e_right] in R^12`` (paper
section III). Recurrent models follow one protocol (``run_recurrent``): reset the state, settle
``settle_steps`` steps on the first sample, then take one step per sample.

``load_model(path)`` restores any model saved by ``lightning.Trainer`` from a module of this
project: the checkpoint records the model's class path (``CheckpointedModel``), so this low layer
never imports the higher ones (baselines) statically.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import torch

__all__ = ["IKModel", "as_inputs", "split_inputs", "offset_segments", "run_recurrent",
           "load_model", "CheckpointedModel", "count_optimizer_step", "CLASS_KEY", "column_stats",
           "STD_FLOOR"]

CLASS_KEY = "torchrc_class"


@runtime_checkable
class IKModel(Protocol):
    """Anything with ``predict(targets, offsets) -> (T, 15)``."""

    def predict(self, targets, offsets) -> torch.Tensor: ...


def _as_tensor(x, name: str, dtype, device) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        t = x
    else:
        try:
            t = torch.as_tensor(np.asarray(x, dtype=np.float64))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be a float tensor or array, got {type(x).__name__}") from exc
    if not (t.is_floating_point() or t.dtype in (torch.int32, torch.int64)):
        raise ValueError(f"{name} must be a float tensor or array, got dtype {t.dtype}")
    t = t.to(dtype=dtype, device=device)
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf")
    return t


def as_inputs(targets, offsets, *, dtype=torch.float32, device=None) -> torch.Tensor:
    """Validate targets/offsets and build the network input sequence.

    targets (T, 2, 3); offsets (T, 2, 3) or (2, 3) (broadcast over T) -> u (T, 12) with
    ``u = [o_left, o_right, e_left, e_right]``. Any float dtype or array-like is accepted; the result
    has ``dtype``/``device``. Raises ``ValueError`` for a wrong shape or NaN/inf.
    """
    e = _as_tensor(targets, "targets", dtype, device)
    o = _as_tensor(offsets, "offsets", dtype, device)
    if e.ndim != 3 or e.shape[1:] != (2, 3):
        raise ValueError(f"targets must have shape (T, 2, 3), got {tuple(e.shape)}")
    if e.shape[0] == 0:
        raise ValueError("targets is empty: need at least one sample (T >= 1)")
    if o.shape == (2, 3):
        o = o.expand(e.shape[0], 2, 3)
    elif o.ndim != 3 or o.shape[1:] != (2, 3) or o.shape[0] != e.shape[0]:
        raise ValueError(
            f"offsets must have shape (2, 3) or (T, 2, 3) with T={e.shape[0]}, got {tuple(o.shape)}"
        )
    return torch.cat([o.reshape(-1, 6), e.reshape(-1, 6)], dim=-1)


def split_inputs(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of :func:`as_inputs`: u (T, 12) -> targets (T, 2, 3), offsets (T, 2, 3)."""
    if u.ndim != 2 or u.shape[-1] != 12:
        raise ValueError(f"u must have shape (T, 12), got {tuple(u.shape)}")
    return u[:, 6:].reshape(-1, 2, 3), u[:, :6].reshape(-1, 2, 3)


def offset_segments(u: torch.Tensor) -> list[slice]:
    """Runs of constant tool-tip offsets in u (T, 12): the training offsets of a served sequence."""
    o = u[:, :6]
    change = (o[1:] != o[:-1]).any(dim=1).nonzero().flatten().tolist()
    bounds = [0] + [c + 1 for c in change] + [u.shape[0]]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


#: Columns that vary less than this (e.g. the fixed left tool-tip offset) get std 1, so
#: ``(x - mean) / std`` maps a constant training column to 0 instead of dividing by 0.
STD_FLOOR = 1e-6


def column_stats(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """x (T, W) -> per-column mean (W,), population std (W,) with ``< STD_FLOOR`` replaced by 1.

    The one normalisation rule of the project (data module, reservoir encoding, baselines).
    """
    mean = x.mean(dim=0)
    std = x.std(dim=0, unbiased=False)
    return mean, torch.where(std < STD_FLOOR, torch.ones_like(std), std)


def run_recurrent(
    reset: Callable[[int], None],
    step: Callable[[torch.Tensor], torch.Tensor],
    u: torch.Tensor,
    settle_steps: int,
) -> torch.Tensor:
    """The recurrent test protocol shared by every recurrent model.

    u (T, B, R) or (T, R) -> outputs (T, B, O) or (T, O). ``reset(B)`` re-initialises the state,
    then ``step`` runs ``settle_steps`` times on ``u[0]`` (outputs discarded) and once per sample.
    """
    squeeze = u.ndim == 2
    if squeeze:
        u = u.unsqueeze(1)
    if settle_steps < 0:
        raise ValueError(f"settle_steps must be >= 0, got {settle_steps}")
    reset(u.shape[1])
    for _ in range(settle_steps):
        step(u[0])
    out = torch.stack([step(u_t) for u_t in u])
    return out.squeeze(1) if squeeze else out


class CheckpointedModel:
    """Mixin for LightningModules: records the class path so ``load_model`` can restore it."""

    def on_save_checkpoint(self, checkpoint: dict) -> None:  # Lightning hook
        cls = type(self)
        checkpoint[CLASS_KEY] = f"{cls.__module__}:{cls.__qualname__}"


def count_optimizer_step(module) -> None:
    """Count one optimisation step for a manual-optimisation LightningModule whose (non-gradient)
    optimizers are stepped directly, not through Lightning's wrapper: ``trainer.global_step``
    then advances, so step-based machinery (``ModelCheckpoint``, loggers) works as usual."""
    trainer = getattr(module, "_trainer", None)
    if trainer is None:
        return
    progress = trainer.fit_loop.epoch_loop.manual_optimization.optim_step_progress
    progress.increment_ready()
    progress.increment_completed()


def load_model(path, map_location="cpu"):
    """Restore any trained torchrc model from a Lightning checkpoint; ready to ``predict``.

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` for a file that is not a
    torchrc checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any unpickling problem means "not a checkpoint"
        raise ValueError(f"{path} is not a readable torch checkpoint: {exc}") from exc
    if not isinstance(ckpt, dict) or CLASS_KEY not in ckpt:
        raise ValueError(f"{path} is not a torchrc model checkpoint (no '{CLASS_KEY}' entry)")
    mod_name, _, qual = ckpt[CLASS_KEY].partition(":")
    try:
        cls = getattr(importlib.import_module(mod_name), qual)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"{path}: model class {ckpt[CLASS_KEY]} cannot be imported: {exc}") from exc
    model = cls.load_from_checkpoint(path, map_location=map_location)
    model.eval()
    return model
