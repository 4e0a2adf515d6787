"""Checkpoints: ``load_model`` restores any trained torchrc model saved by ``lightning.Trainer``.

The checkpoint records the model's class path (:class:`CheckpointedModel`), so this layer never
imports the higher ones (baselines) statically.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import torch

__all__ = ["CLASS_KEY", "CheckpointedModel", "count_optimizer_step", "load_model"]

CLASS_KEY = "torchrc_class"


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
