"""The registry of model kinds: the names under which a checkpoint says what it holds.

    model_class("mlp")                -> torchrc.baselines.mlp.MLPIK
    kind_of(MLPIK) / kind_of(model)   -> "mlp"
    kind_from_class_path("torchrc.reservoir_ik:ReservoirIK")  -> "reservoir"   (old checkpoints)

``torchrc.load_model`` resolves a checkpoint's class ONLY through this table: a checkpoint names a
kind (``torchrc_kind``), or, when written before kinds existed, a class path that is one of the
known aliases below. Nothing else is imported, so a checkpoint cannot make torchrc import an
arbitrary callable. Kinds map to import paths inside torchrc (imported on first use, so this layer
does not import the baselines statically); ``register_kind`` adds a user's own class.
"""

from __future__ import annotations

import importlib

__all__ = ["KINDS", "CLASS_ALIASES", "model_class", "kind_of", "kind_from_class_path",
           "register_kind"]

#: kind -> "module:qualname" (inside torchrc)
KINDS: dict[str, str] = {
    "reservoir": "torchrc.models.reservoir_ik:ReservoirIK",
    "esn": "torchrc.baselines.esn:ESNIK",
    "mlp": "torchrc.baselines.mlp:MLPIK",
    "rnn": "torchrc.baselines.rnn:RNNIK",
    "babbling": "torchrc.babbling.module:GoalBabbling",
}

#: class paths recorded by earlier versions -> kind (checkpoints written before the renovation)
CLASS_ALIASES: dict[str, str] = {
    "torchrc.reservoir_ik:ReservoirIK": "reservoir",
    "torchrc.models.reservoir_ik:ReservoirIK": "reservoir",
    "torchrc.baselines.esn:ESNIK": "esn",
    "torchrc.baselines.mlp:MLPIK": "mlp",
    "torchrc.baselines.rnn:RNNIK": "rnn",
}

_registered: dict[str, type] = {}


def register_kind(kind: str, cls: type) -> None:
    """Make a class loadable by ``load_model`` under a kind name.

    Parameters
    ----------
    kind : str
        The new kind (the kinds of torchrc are fixed).
    cls : type
        A user's own IK module class.
    """
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"kind must be a non-empty string, got {kind!r}")
    if kind in KINDS:
        raise ValueError(f"kind '{kind}' is torchrc's own ({KINDS[kind]}); choose another name")
    if not isinstance(cls, type):
        raise TypeError(f"cls must be a class, got {type(cls).__name__}")
    _registered[kind] = cls


def model_class(kind: str) -> type:
    """The class registered under a kind.

    Parameters
    ----------
    kind : str
        A model kind (``"reservoir"``, ``"mlp"``, ...).

    Returns
    -------
    type
        Its class.

    Raises
    ------
    ValueError
        Naming the known kinds, for an unknown one.
    """
    if kind in _registered:
        return _registered[kind]
    if kind not in KINDS:
        raise ValueError(f"unknown model kind {kind!r}; known kinds are {sorted(KINDS) + sorted(_registered)}")
    mod, _, qual = KINDS[kind].partition(":")
    return getattr(importlib.import_module(mod), qual)


def kind_of(obj: object) -> str | None:
    """The kind of a model class or instance.

    Parameters
    ----------
    obj : object
        A model class or instance.

    Returns
    -------
    str or None
        Its kind, or None for a class that is not registered.
    """
    cls = obj if isinstance(obj, type) else type(obj)
    for kind, c in _registered.items():
        if c is cls:
            return kind
    path = f"{cls.__module__}:{cls.__qualname__}"
    for kind, p in KINDS.items():
        if p == path:
            return kind
    return None


def kind_from_class_path(path: str) -> str:
    """The kind of a recorded class path.

    Parameters
    ----------
    path : str
        ``"module:QualName"`` as a checkpoint records it (current or an old alias).

    Returns
    -------
    str
        The kind.

    Raises
    ------
    ValueError
        For any other path.
    """
    if isinstance(path, str):
        if path in CLASS_ALIASES:
            return CLASS_ALIASES[path]
        for kind, p in KINDS.items():
            if p == path:
                return kind
        for kind, c in _registered.items():
            if f"{c.__module__}:{c.__qualname__}" == path:
                return kind
    raise ValueError(f"model class {path!r} is not a torchrc model kind; known kinds are "
                     f"{sorted(KINDS) + sorted(_registered)}")
