"""Checkpoints: ``load_model`` restores any trained torchrc model saved by ``lightning.Trainer``.

The checkpoint records the model's kind (``torchrc_kind``, :mod:`torchrc.models.registry`) and, for
older readers, its class path (``torchrc_class``). ``load_model`` resolves the class only through
the registry (old class paths are aliases of their kinds), so this layer never imports the higher
ones (baselines) statically and a checkpoint cannot name an arbitrary class.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import torch

from torchrc.models import registry

__all__ = ["CLASS_KEY", "KIND_KEY", "CheckpointedModel", "checkpoint_kind", "count_optimizer_step",
           "load_model"]

CLASS_KEY = "torchrc_class"
KIND_KEY = "torchrc_kind"
#: Hyper-parameter entries LightningCLI adds that are not constructor arguments (their class path
#: is the one at save time; the class comes from the registry instead).
_CLI_KEYS = ("_instantiator", "_class_path")


class CheckpointedModel:
    """Mixin for LightningModules: records kind and class path so ``load_model`` can restore it."""

    def on_save_checkpoint(self, checkpoint: dict) -> None:  # Lightning hook
        cls = type(self)
        checkpoint[CLASS_KEY] = f"{cls.__module__}:{cls.__qualname__}"
        kind = registry.kind_of(cls)
        if kind is not None:
            checkpoint[KIND_KEY] = kind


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


def checkpoint_kind(ckpt: dict, path="checkpoint") -> str:
    """The registry kind a loaded checkpoint dict holds (``ValueError`` when it names none)."""
    if not isinstance(ckpt, dict) or (KIND_KEY not in ckpt and CLASS_KEY not in ckpt):
        raise ValueError(f"{path} is not a torchrc model checkpoint (no '{CLASS_KEY}' entry)")
    try:
        if KIND_KEY in ckpt:
            kind = ckpt[KIND_KEY]
            if not isinstance(kind, str):
                raise ValueError(f"model kind {kind!r} is not a string")
            registry.model_class(kind)  # an unknown kind -> ValueError naming the known ones
            return kind
        return registry.kind_from_class_path(ckpt[CLASS_KEY])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def load_model(path, map_location="cpu"):
    """Restore any trained torchrc model from a Lightning checkpoint; ready to ``predict``.

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` for a file that is not a
    torchrc checkpoint or names no known model kind.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any unpickling problem means "not a checkpoint"
        raise ValueError(f"{path} is not a readable torch checkpoint: {exc}") from exc
    cls = registry.model_class(checkpoint_kind(ckpt, path))
    model = _build(cls, ckpt, path)
    model.eval()
    return model


def _build(cls, ckpt: dict, path: Path):
    """The model from its saved hyper-parameters, then its weights (strict), like Lightning's
    ``load_from_checkpoint`` but with the class from the registry: a LightningCLI checkpoint's
    ``_class_path`` (which moved with the renovation) is not used."""
    hp = {k: v for k, v in (ckpt.get("hyper_parameters") or {}).items() if k not in _CLI_KEYS}
    params = inspect.signature(cls.__init__).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        hp = {k: v for k, v in hp.items() if k in params}
    model = cls(**hp)
    model.on_load_checkpoint(ckpt)
    model.load_state_dict(ckpt["state_dict"], strict=True)
    return model
