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

from torchrc.data.cache import DATA_VERSION, cache_dir, cache_key, cached
from torchrc.data.groundtruth import TrainingSet, default_controller, ground_truth, training_set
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


def __getattr__(name: str):
    """``PaperData`` (a LightningDataModule) is imported on first use, so ``import torchrc.data``
    does not load Lightning."""
    if name == "PaperData":
        from torchrc.data.module import PaperData

        return PaperData
    raise AttributeError(f"module 'torchrc.data' has no attribute {name!r}")
