"""Checkpoints: ``load_model`` restores any trained torchrc model saved by ``lightning.Trainer``.

What a checkpoint must hold, and what ``load_model`` checks before it builds anything:

* it is read with ``torch.load(weights_only=True)``: plain containers, numbers, strings and tensors
  only (Lightning's checkpoints need no other type; ``SAFE_GLOBALS`` lists the few allowed
  classes), so a crafted file cannot run code;
* the model class comes only from the registry of model kinds (``torchrc.models.registry``):
  the checkpoint records its kind (``torchrc_kind``) and, for older readers, its class path
  (``torchrc_class``); old class paths are aliases of their kinds; anything else is refused;
* the Lightning entries ``state_dict`` and ``hyper_parameters`` are present;
* the SHA-256 digest of *everything in the file* torchrc or Lightning reads
  (``torchrc_file_digest``: weights, hyper-parameters, optimizer and scheduler states, loops,
  callback states, generator states, ... -- every entry but the digests themselves, written at
  save time by ``CheckpointedModel`` after every other entry, ``content_digest``)
  matches: a flipped bit in the hyper-parameters or an Adam moment is an error, not a different
  network; a checkpoint with only the older weights digest (``torchrc_digest``) is checked on its
  weights and loads with a warning that the rest is not covered; one without digests loads with
  a warning;
* every floating-point tensor of the weights is finite.

Errors are ``ValueError`` naming the file (and the tensor). The model is built from its
hyper-parameters and the weights loaded strictly, so nothing in the file chooses what is imported.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import io
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from torchrc.compat.lightning import count_manual_optimizer_step
from torchrc.devices import check_device
from torchrc.models import registry
from torchrc.types import Device

if TYPE_CHECKING:
    import lightning as L

    from torchrc.models.base import IKModule

__all__ = ["CLASS_KEY", "DIGEST_KEY", "FILE_DIGEST_KEY", "KIND_KEY", "SAFE_GLOBALS",
           "CheckpointedModel", "checkpoint_kind", "check_device", "content_digest",
           "count_optimizer_step", "load_model", "verify_checkpoint", "weights_digest"]

CLASS_KEY = "torchrc_class"
KIND_KEY = "torchrc_kind"
DIGEST_KEY = "torchrc_digest"
FILE_DIGEST_KEY = "torchrc_file_digest"
def _safe_globals() -> list:
    """Classes a checkpoint may contain besides what ``weights_only`` always allows (dict,
    OrderedDict, list, tuple, numbers, str, None, tensors): Lightning's ``AttributeDict`` (a plain
    dict subclass some Lightning versions store as ``hyper_parameters``). Lightning 2.6 writes
    ``hyper_parameters`` as a dict of plain values (LightningCLI adds the strings ``_class_path``
    and ``_instantiator``); loops, callback states (ModelCheckpoint: paths, scores as tensors),
    optimizer and LambdaLR/ExponentialLR states are plain containers of numbers and tensors."""
    from lightning.fabric.utilities.data import AttributeDict

    return [AttributeDict]


#: See ``_safe_globals``.
SAFE_GLOBALS = _safe_globals()
#: Hyper-parameter entries LightningCLI adds that are not constructor arguments.
_CLI_KEYS = ("_instantiator", "_class_path")


def weights_digest(state_dict: Mapping[str, torch.Tensor]) -> str:
    """SHA-256 over a state dict: every entry's name, dtype, shape and bytes, in sorted order.

    Parameters
    ----------
    state_dict : mapping of str to torch.Tensor
        A module's ``state_dict()``.

    Returns
    -------
    str
        The hex digest.
    """
    h = hashlib.sha256()
    for name in sorted(state_dict):
        v = state_dict[name]
        h.update(name.encode())
        if isinstance(v, torch.Tensor):
            t = v.detach().cpu().contiguous()
            h.update(f"{t.dtype}{tuple(t.shape)}".encode())
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
        else:
            h.update(repr(v).encode())
    return h.hexdigest()


def _feed(h, v, depth: int = 0) -> None:
    """Canonical bytes of a checkpoint value into the hash ``h`` (type-tagged, so 1, 1.0, "1",
    True, (1,) and [1] all differ; mappings in sorted key order)."""
    if depth > 200:
        raise ValueError("checkpoint structure nested too deeply")
    if isinstance(v, torch.Tensor):
        t = v.detach().cpu().contiguous()
        h.update(f"T{t.dtype}{tuple(t.shape)}:".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    elif isinstance(v, dict):
        items = sorted(v.items(), key=lambda kv: (type(kv[0]).__name__, repr(kv[0])))
        h.update(f"D{len(items)}:".encode())
        for k, x in items:
            _feed(h, k, depth + 1)
            _feed(h, x, depth + 1)
    elif isinstance(v, (list, tuple)):
        h.update(f"{'L' if isinstance(v, list) else 'U'}{len(v)}:".encode())
        for x in v:
            _feed(h, x, depth + 1)
    elif isinstance(v, (set, frozenset)):
        h.update(f"S{len(v)}:".encode())
        for r in sorted(repr(x) for x in v):
            h.update(r.encode() + b";")
    else:
        r = f"{type(v).__name__}:{v!r}".encode()
        h.update(f"V{len(r)}:".encode() + r)


def content_digest(checkpoint: dict) -> str:
    """SHA-256 over every entry of a checkpoint dict except the digests themselves.

    Parameters
    ----------
    checkpoint : dict
        A checkpoint as Lightning saves it (nested dicts, lists, tensors and plain values).

    Returns
    -------
    str
        The hex digest of the entries' names, dtypes, shapes, bytes and values.
    """
    h = hashlib.sha256()
    _feed(h, {k: v for k, v in checkpoint.items() if k not in (DIGEST_KEY, FILE_DIGEST_KEY)})
    return h.hexdigest()


class CheckpointedModel:
    """Mixin for LightningModules: records kind, class path, the weights digest and the digest of
    the whole checkpoint at save time. Subclasses that add entries in ``on_save_checkpoint`` add
    them *before* calling ``super().on_save_checkpoint`` (Lightning calls the module's hook after
    every other entry is in place), so the file digest covers them."""

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        """Lightning hook: add the class path, the model kind and the weight and file digests.

        Parameters
        ----------
        checkpoint : dict
            The checkpoint Lightning is about to write (changed in place).
        """
        cls = type(self)
        checkpoint[CLASS_KEY] = f"{cls.__module__}:{cls.__qualname__}"
        kind = registry.kind_of(cls)
        if kind is not None:
            """Lightning hook: add the class path, the model kind and the weight and file digests."""
            checkpoint[KIND_KEY] = kind
        if "state_dict" in checkpoint:
            checkpoint[DIGEST_KEY] = weights_digest(checkpoint["state_dict"])
        checkpoint[FILE_DIGEST_KEY] = content_digest(checkpoint)


def count_optimizer_step(module: L.LightningModule) -> None:
    """Count one optimisation step of a manual-optimisation module.

    For a module whose (non-gradient) optimizers are stepped directly, not through Lightning's
    wrapper: ``trainer.global_step`` then advances, so step-based machinery
    (``ModelCheckpoint``, loggers) works as usual
    (``torchrc.compat.lightning.count_manual_optimizer_step``; no-op without a trainer).

    Parameters
    ----------
    module : lightning.pytorch.LightningModule
        The module, with ``automatic_optimization = False``.
    """
    count_manual_optimizer_step(module)


def checkpoint_kind(ckpt: dict, path: str | Path = "checkpoint") -> str:
    """The registry kind a loaded checkpoint dict holds.

    Parameters
    ----------
    ckpt : dict
        A loaded checkpoint.
    path : str or Path, default "checkpoint"
        Its name in error messages.

    Returns
    -------
    str
        The model kind (``"reservoir"``, ``"mlp"``, ...).

    Raises
    ------
    ValueError
        When the checkpoint names no known kind.
    """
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


def _read(path: Path, map_location) -> dict:
    data = path.read_bytes()  # read once: what is verified is what is built
    allow = getattr(torch.serialization, "safe_globals", None)  # torch >= 2.5
    try:
        with allow(SAFE_GLOBALS) if allow is not None else contextlib.nullcontext():
            return torch.load(io.BytesIO(data), map_location=map_location, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling problem means "not a checkpoint"
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if "Weights only load failed" in str(exc) or "Unsupported global" in str(exc):
            msg = ("it contains objects other than tensors and plain values, which torchrc does "
                   "not load (weights_only=True): " + next(
                       (ln.strip() for ln in str(exc).splitlines() if "GLOBAL" in ln), msg))
        raise ValueError(f"{path} is not a readable torch checkpoint: {msg}") from None


def _verify(ckpt: dict, path: Path) -> None:
    missing = [k for k in ("state_dict", "hyper_parameters") if k not in ckpt]
    if missing:
        raise ValueError(f"{path} is not a Lightning checkpoint: no {', '.join(map(repr, missing))} "
                         "entry (save models with lightning's trainer.save_checkpoint)")
    sd = ckpt["state_dict"]
    if not isinstance(sd, dict) or not isinstance(ckpt["hyper_parameters"], dict):
        raise ValueError(f"{path}: 'state_dict' and 'hyper_parameters' must be dicts")
    digest, full = ckpt.get(DIGEST_KEY), ckpt.get(FILE_DIGEST_KEY)
    if digest is None and full is None:
        warnings.warn(f"{path} has no weights digest (written before torchrc recorded one); its "
                      "integrity cannot be checked", UserWarning, stacklevel=3)
    if digest is not None and digest != weights_digest(sd):
        raise ValueError(f"{path}: the weights do not match the digest stored when the checkpoint "
                         "was saved (the file is corrupted or was modified)")
    if full is not None and full != content_digest(ckpt):
        raise ValueError(f"{path}: the checkpoint's contents (hyper-parameters, optimizer or "
                         "training state) do not match the digest stored when it was saved (the "
                         "file is corrupted or was modified)")
    if full is None and digest is not None:
        warnings.warn(f"{path} was written by an older torchrc: its digest covers the weights "
                      "only, not the hyper-parameters or the optimizer state", UserWarning,
                      stacklevel=3)
    for name, t in sd.items():
        if isinstance(t, torch.Tensor) and (t.is_floating_point() or t.is_complex()) \
                and not torch.isfinite(t).all():
            raise ValueError(f"{path}: tensor '{name}' contains NaN or inf")


def _build(cls, ckpt: dict, path: Path):
    hp = {k: v for k, v in ckpt["hyper_parameters"].items() if k not in _CLI_KEYS}
    params = inspect.signature(cls.__init__).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        hp = {k: v for k, v in hp.items() if k in params}
    try:
        model = cls(**hp)
        model.on_load_checkpoint(ckpt)
        model.load_state_dict(ckpt["state_dict"], strict=True)
    except (TypeError, RuntimeError, KeyError) as exc:
        raise ValueError(f"{path}: the checkpoint does not fit {cls.__name__}: {exc}") from None
    return model


def verify_checkpoint(path: str | Path) -> str:
    """Check a checkpoint file without building a model (the checks of ``load_model``).

    Readable with ``weights_only=True``, a known model kind, its weights digest and finite
    tensors. ``torchrc fit --ckpt_path`` runs it before Lightning resumes from the file.

    Parameters
    ----------
    path : str or Path
        The checkpoint file.

    Returns
    -------
    str
        The model kind.

    Raises
    ------
    FileNotFoundError
        For a missing file.
    ValueError
        Naming the file, for any failed check.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    ckpt = _read(path, "cpu")
    kind = checkpoint_kind(ckpt, path)
    _verify(ckpt, path)
    return kind


def load_model(path: str | Path, map_location: Device | None = "cpu",
               robot: str | None = None) -> IKModule:  # fmt: skip
    """Restore any trained torchrc model from a Lightning checkpoint; ready to ``predict``.

    Parameters
    ----------
    path : str or Path
        The checkpoint file.
    map_location : torch.device or str, default "cpu"
        Where the weights go (as ``torch.load`` takes it).
    robot : str, optional
        The robot the caller means (a name or robot.yaml); a checkpoint trained for another
        robot (its ``robot`` hyperparameter) is refused.

    Returns
    -------
    IKModule
        The model, in eval mode (a ``ReservoirIK``, an MLP, ...).

    Raises
    ------
    FileNotFoundError
        For a missing file.
    ValueError
        For a file that is not a torchrc checkpoint, names no known model kind, fails its
        digest, holds NaN/inf weights (module docstring), or was trained for another robot.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    check_device(map_location)
    ckpt = _read(path, map_location)
    cls = registry.model_class(checkpoint_kind(ckpt, path))
    _verify(ckpt, path)
    own = (ckpt.get("hyper_parameters") or {}).get("robot", "asimo")
    if robot is not None and str(robot) != str(own):
        from torchrc.robot.load import robot_identity  # the same robot.yaml anywhere: its name

        robot, own = robot_identity(robot), robot_identity(own)
    if robot is not None and str(robot) != str(own):
        raise ValueError(f"{path}: the checkpoint was trained for robot {own!r}, not {robot!r} "
                         "(its outputs are that robot's joints)")
    model = _build(cls, ckpt, path)
    model.eval()
    return model
