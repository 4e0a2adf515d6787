"""Training and test data of the paper: offsets (Table II), target patterns (Fig. 4, 5, 2b, 7),
ground truth through the whole-body controller, an on-disk cache and a LightningDataModule.

::

    torchrc.data.TRAIN_OFFSETS, TEST_OFFSETS     # Table II, name -> (2, 3) [left, right]
    torchrc.data.training_pattern()               # (256, 2, 3) concurrent circles (Fig. 4)
    ts = torchrc.data.training_set()              # u (1024, 12), d (1024, 15), cached on disk
    torchrc.data.circle(0.2), line(a, b, n), static(targets, n)   # test motions
    torchrc.data.sweep_offset("x", 0.1)           # Fig. 7 offsets
    q = torchrc.data.ground_truth(targets, offsets)               # any motion, via the controller
    torchrc.data.PaperData(mode="sequence" | "samples")           # LightningDataModule
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load on first use
    from torchrc.data.cache import DATA_VERSION, cache_dir, cache_key, cached
    from torchrc.data.groundtruth import TrainingSet, default_controller, ground_truth, training_set
    from torchrc.data.module import PaperData
    from torchrc.data.offsets import (
        DEFAULT_OFFSET,
        LEFT_OFFSET,
        OFFSET_DIRECTIONS,
        TEST_OFFSETS,
        TRAIN_OFFSETS,
        offset,
        sweep_offset,
        sweep_offsets,
    )
    from torchrc.data.patterns import (
        CENTER_Y,
        CENTER_Z,
        LEFT_CENTER,
        LINE_END,
        LINE_START,
        PLANE_X,
        RIGHT_CENTER,
        STATIC_TARGET,
        TRAIN_LENGTH,
        TRAIN_RADIUS,
        TRAIN_REVOLUTIONS,
        circle,
        circle_points,
        line,
        static,
        training_pattern,
    )
    from torchrc.data.workspace import Placement, placement

__all__ = [
    "Placement",
    "placement",
    "CENTER_Y",
    "CENTER_Z",
    "DATA_VERSION",
    "DEFAULT_OFFSET",
    "LEFT_CENTER",
    "LINE_END",
    "LINE_START",
    "STATIC_TARGET",
    "LEFT_OFFSET",
    "OFFSET_DIRECTIONS",
    "PLANE_X",
    "RIGHT_CENTER",
    "TEST_OFFSETS",
    "TRAIN_LENGTH",
    "TRAIN_OFFSETS",
    "TRAIN_RADIUS",
    "TRAIN_REVOLUTIONS",
    "PaperData",
    "TrainingSet",
    "cache_dir",
    "cache_key",
    "cached",
    "circle",
    "circle_points",
    "default_controller",
    "ground_truth",
    "line",
    "offset",
    "static",
    "sweep_offset",
    "sweep_offsets",
    "training_pattern",
    "training_set",
]


#: Public name -> the submodule defining it (imported on first use, so ``import torchrc.data``
#: or one of its submodules loads neither the controller's ground truth nor Lightning).
_WHERE = {
    "DATA_VERSION": "cache",
    "cache_dir": "cache",
    "cache_key": "cache",
    "cached": "cache",
    "TrainingSet": "groundtruth",
    "default_controller": "groundtruth",
    "ground_truth": "groundtruth",
    "training_set": "groundtruth",
    "DEFAULT_OFFSET": "offsets",
    "LEFT_OFFSET": "offsets",
    "OFFSET_DIRECTIONS": "offsets",
    "TEST_OFFSETS": "offsets",
    "TRAIN_OFFSETS": "offsets",
    "offset": "offsets",
    "sweep_offset": "offsets",
    "sweep_offsets": "offsets",
    "CENTER_Y": "patterns",
    "CENTER_Z": "patterns",
    "LEFT_CENTER": "patterns",
    "LINE_END": "patterns",
    "LINE_START": "patterns",
    "PLANE_X": "patterns",
    "RIGHT_CENTER": "patterns",
    "STATIC_TARGET": "patterns",
    "TRAIN_LENGTH": "patterns",
    "TRAIN_RADIUS": "patterns",
    "TRAIN_REVOLUTIONS": "patterns",
    "circle": "patterns",
    "circle_points": "patterns",
    "line": "patterns",
    "static": "patterns",
    "training_pattern": "patterns",
    "Placement": "workspace",
    "placement": "workspace",
    "PaperData": "module",
}


_SUBMODULES = {"cache", "groundtruth", "inputs", "module", "offsets", "patterns", "workspace"}


def __getattr__(name: str):
    """Import the submodule defining ``name`` on first use (PEP 562)."""
    import importlib

    if name in _SUBMODULES:  # ``torchrc.data.inputs`` after a bare ``import torchrc.data``
        return importlib.import_module(f"torchrc.data.{name}")
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'torchrc.data' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"torchrc.data.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
