"""Lightning internals torchrc depends on (every read of Lightning's private state lives here).

* ``attached_trainer`` -- the trainer a ``LightningModule`` is attached to, or None. The
  public ``module.trainer`` raises when none is; the private ``_trainer`` does not.
* ``count_manual_optimizer_step`` -- one optimisation step for a manual-optimisation module
  whose (non-gradient) optimizers are stepped directly, not through Lightning's wrapper: it
  advances ``trainer.fit_loop.epoch_loop.manual_optimization.optim_step_progress``, so
  ``trainer.global_step`` and step-based machinery (``ModelCheckpoint``, loggers) work as usual.
* ``replay_iterator_seed`` -- Lightning creates an epoch's DataLoader iterator in
  ``FitLoop.setup_data``, before any module hook runs; creating it draws the iterator's base seed
  (one ``int64``) from ``loader.generator``. A resumed run restores that generator in a hook, after
  the draw, so it repeats the draw to stay in step with an uninterrupted run.

Nothing here imports Lightning (the functions take its objects); ``SUPPORTED`` is the range of
the ``lightning`` requirement in ``pyproject.toml``, and ``tests/test_compat.py`` checks the
installed version against it and each private name on a real ``Trainer``.
"""

from __future__ import annotations

from typing import Any

import torch

__all__ = ["SUPPORTED", "attached_trainer", "count_manual_optimizer_step", "replay_iterator_seed"]

#: The Lightning versions this module was checked against: ``(lowest, first unsupported)``.
SUPPORTED: tuple[str, str] = ("2.2", "3")


def attached_trainer(module: Any) -> Any | None:
    """The ``lightning.pytorch.Trainer`` a module is attached to.

    Parameters
    ----------
    module : lightning.pytorch.LightningModule
        The module.

    Returns
    -------
    lightning.pytorch.Trainer or None
        Its trainer, or None outside ``Trainer.fit`` / ``validate`` / ``test`` / ``predict``.
    """
    return getattr(module, "_trainer", None)


def count_manual_optimizer_step(module: Any) -> None:
    """Count one optimisation step of a manual-optimisation module (no-op without a trainer).

    Parameters
    ----------
    module : lightning.pytorch.LightningModule
        A module with ``automatic_optimization = False`` that stepped its optimizers itself.
    """
    trainer = attached_trainer(module)
    if trainer is None:
        return
    progress = trainer.fit_loop.epoch_loop.manual_optimization.optim_step_progress
    progress.increment_ready()
    progress.increment_completed()


def replay_iterator_seed(loader: Any) -> None:
    """Repeat the base-seed draw that creating ``iter(loader)`` made from ``loader.generator``.

    Parameters
    ----------
    loader : torch.utils.data.DataLoader
        The train dataloader whose generator state was just restored; a loader without a
        ``torch.Generator`` of its own is left alone.
    """
    own = getattr(loader, "generator", None)
    if isinstance(own, torch.Generator):
        torch.empty((), dtype=torch.int64).random_(generator=own)
