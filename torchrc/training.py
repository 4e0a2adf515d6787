"""Configured training: packaged YAML configs -> model, data and trainer through LightningCLI.

``torchrc fit --config NAME`` and ``torchrc reproduce`` both go through ``build``, so a model is
configured in one place: its YAML in ``torchrc/configs/`` (``known_configs()``), overridable from
the command line with jsonargparse syntax (``--model.init_args.seed 3``, ``--trainer.max_epochs``).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.cli import LightningCLI

__all__ = ["CONFIG_DIR", "known_configs", "config_path", "build", "seed_overrides", "EpochBar", "TorchrcCLI"]

CONFIG_DIR = Path(__file__).parent / "configs"


def known_configs() -> list[str]:
    """Names of the packaged configs (``torchrc/configs/*.yaml``)."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def config_path(config: str | os.PathLike) -> Path:
    """The file of a config.

    Parameters
    ----------
    config : str or os.PathLike
        A packaged config name (``"reservoir"``) or a .yaml/.yml/.json path.

    Returns
    -------
    Path
        An existing file.

    Raises
    ------
    KeyError
        An unknown name (the message lists the known configs).
    FileNotFoundError
        A missing file.
    """
    s = str(config)
    if s in known_configs():
        return CONFIG_DIR / f"{s}.yaml"
    p = Path(s)
    if p.suffix in (".yaml", ".yml", ".json"):
        if not p.is_file():
            raise FileNotFoundError(f"config file not found: {p}")
        return p
    raise KeyError(f"unknown config '{s}'; packaged configs are {known_configs()} "
                   "(or pass a path to a .yaml file)")


def seed_overrides(config: str | os.PathLike, seed: int) -> list[str]:
    """The command-line overrides that seed a run of a config.

    ``--seed_everything`` always, plus ``--model.init_args.seed`` / ``--data.init_args.seed``
    where the configured class takes a ``seed`` (Lightning refuses differing duplicate hparams).

    Parameters
    ----------
    config : str or os.PathLike
        As ``config_path``.
    seed : int
        The seed.

    Returns
    -------
    list of str
        The overrides.
    """
    import importlib
    import inspect

    import yaml

    cfg = yaml.safe_load(config_path(config).read_text())
    args = ["--seed_everything", str(seed)]
    for part in ("model", "data"):
        mod, _, cls = cfg[part]["class_path"].rpartition(".")
        klass = getattr(importlib.import_module(mod), cls)
        if "seed" in inspect.signature(klass.__init__).parameters:
            args += [f"--{part}.init_args.seed", str(seed)]
    return args


class TorchrcCLI(LightningCLI):
    """LightningCLI over any LightningModule / LightningDataModule (``class_path`` in YAML).

    The robot: ``--model.init_args.robot X`` also sets the data module's robot (unless that is
    given too; two different robots are an error). The seed likewise: ``--model.init_args.seed
    3`` also seeds the data module (Lightning refuses differing duplicate hyper-parameters)."""

    def before_fit(self) -> None:
        """Resuming (``--ckpt_path``): the file passes torchrc's checks first (weights only,
        a known model kind, the weights digest, finite tensors), so a corrupted or edited
        checkpoint is an error naming it, not a silently different network."""
        path = self.config["fit"].get("ckpt_path") if self.subcommand == "fit" else None
        if path and path not in ("last", "best", "hpc", "registry"):
            from torchrc.models.checkpoint import verify_checkpoint

            verify_checkpoint(path)

    def fit(self, model: L.LightningModule, **kwargs: Any) -> None:
        """``trainer.fit``; ``--ckpt_path last`` with no last checkpoint is an error (Lightning
        would warn and train from scratch).

        Parameters
        ----------
        model : LightningModule
            The model.
        **kwargs
            ``Trainer.fit``'s other arguments (``datamodule``, ``ckpt_path``, ...).

        Raises
        ------
        ValueError
            ``ckpt_path="last"`` and no last checkpoint exists.
        """
        if kwargs.get("ckpt_path") != "last":
            return self.trainer.fit(model, **kwargs)
        import warnings

        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=r".*there is no last checkpoint available")
            try:
                return self.trainer.fit(model, **kwargs)
            except UserWarning as exc:
                raise ValueError("--ckpt_path last: there is no last checkpoint to resume from "
                                 f"({self.trainer.default_root_dir}); drop --ckpt_path to train "
                                 "from scratch") from exc

    def before_instantiate_classes(self) -> None:
        cfg = self.config.get(self.subcommand) if self.subcommand else self.config
        try:
            m, d = cfg["model"]["init_args"], cfg["data"]["init_args"]
        except (KeyError, TypeError):
            return
        for key, default in (("robot", "asimo"), ("seed", 0)):
            a, b = m.get(key), d.get(key)
            if a is None or b is None or a == b:
                continue
            if b == default:            # the data module's default: follow the model
                d[key] = a
            elif a == default:
                m[key] = b
            else:
                raise ValueError(f"model {key} {a!r} and data {key} {b!r} differ (give one, "
                                 f"or the same to both)")


def _expand_config_args(args: list[str]) -> list[str]:
    """Resolve ``--config NAME`` (packaged names) to paths."""
    out = list(args)
    for i, a in enumerate(out):
        if a == "--config" and i + 1 < len(out):
            out[i + 1] = str(config_path(out[i + 1]))
        elif a.startswith("--config="):
            out[i] = "--config=" + str(config_path(a.split("=", 1)[1]))
    return out


def _verify_resume_arg(args: list[str]) -> None:
    """A ``--ckpt_path FILE`` on the command line passes torchrc's checks before LightningCLI
    reads the file's hyper-parameters (which it does while parsing, before ``before_fit``)."""
    for i, a in enumerate(args):
        path = args[i + 1] if a == "--ckpt_path" and i + 1 < len(args) else (
            a.split("=", 1)[1] if a.startswith("--ckpt_path=") else None)
        if path and path not in ("last", "best", "hpc", "registry"):
            from torchrc.models.checkpoint import verify_checkpoint

            verify_checkpoint(path)


def run_cli(args: list[str]) -> None:
    """``torchrc fit ...``: LightningCLI with its subcommands (fit, validate, ...)."""
    args = _expand_config_args(args)
    _verify_resume_arg(args)
    old = sys.argv
    try:
        sys.argv = ["torchrc"]  # the arguments come through ``args``, not the process's argv
        TorchrcCLI(L.LightningModule, L.LightningDataModule, subclass_mode_model=True,
                   subclass_mode_data=True, args=args, save_config_kwargs={"overwrite": True},
                   parser_kwargs={"prog": "torchrc", "default_env": False})
    finally:
        sys.argv = old


def build(config: str | os.PathLike, overrides: Sequence[str] = (),
          trainer_defaults: dict | None = None) -> LightningCLI:
    """Instantiate model, datamodule and trainer from a config without running anything.

    Parameters
    ----------
    config : str or os.PathLike
        As ``config_path``.
    overrides : sequence of str, optional
        Extra command-line style arguments, e.g. ``["--model.init_args.seed", "3"]``.
    trainer_defaults : dict, optional
        Defaults of the ``Trainer``'s arguments (the config and overrides win).

    Returns
    -------
    LightningCLI
        With ``.model``, ``.datamodule``, ``.trainer``.
    """
    args = ["--config", str(config_path(config)), *map(str, overrides)]
    old = sys.argv
    try:
        sys.argv = ["torchrc"]  # LightningCLI reads the program name from here
        return TorchrcCLI(L.LightningModule, L.LightningDataModule, subclass_mode_model=True,
                          subclass_mode_data=True, args=args, run=False,
                          save_config_callback=None, trainer_defaults=trainer_defaults or {},
                          seed_everything_default=0)
    finally:
        sys.argv = old


class EpochBar(L.Callback):
    """A tqdm bar over epochs (Lightning's own bar counts batches: one per epoch here).

    Parameters
    ----------
    desc : str, default "train"
        The bar's label.
    metrics : sequence of str
        Logged metrics shown after each epoch (those present).
    """

    def __init__(self, desc: str = "train",
                 metrics: Sequence[str] = ("train/rms_joint", "train/tool_tip_error",
                                           "train/loss")) -> None:
        self.desc, self.metrics, self.bar = desc, metrics, None

    def on_train_start(self, trainer, pl_module):
        from tqdm.auto import tqdm
        self.bar = tqdm(total=trainer.max_epochs, desc=self.desc, unit="epoch", leave=False,
                        dynamic_ncols=True)

    def on_train_epoch_end(self, trainer, pl_module):
        if self.bar is None:
            return
        m = trainer.callback_metrics
        self.bar.set_postfix({k.split("/")[-1]: f"{float(m[k]):.4g}" for k in self.metrics if k in m})
        self.bar.update(1)

    def on_train_end(self, trainer, pl_module):
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def on_exception(self, trainer, pl_module, exception):
        """An error or an interrupt: the bar is cleared so the message starts on its own line."""
        self.on_train_end(trainer, pl_module)
