"""torchrc: reservoir computing and learned whole-body inverse kinematics for humanoid tool use.

Reproduces Rolf, Steil & Gienger, "Learning Flexible Full Body Kinematics for Humanoid Tool Use".
The subpackages follow the data flow::

    robot (URDF, kinematics, controller) -> data (offsets, patterns, ground truth)
        -> reservoir + optim (network, BPDC, IP) -> models (IK protocol, LightningModules)
        -> eval (eq. 6, sweeps, summaries) -> paper (reproduce, report, figures)

    robot = torchrc.load_robot("asimo")
    q = torchrc.WholeBodyController(robot).track(targets, offsets)     # ground truth
    model = torchrc.load_model("runs/paper/checkpoints/reservoir-seed0.ckpt")
    torchrc.tool_tip_error(robot, model.predict(targets, offsets), targets, offsets)   # eq. (6)

The top-level names are loaded on first use (module ``__getattr__``), so ``import torchrc`` costs
little more than ``import torch``; the training stack (Lightning, TensorBoard, matplotlib) is
imported only by the code that trains, logs or draws.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from torchrc.version import __version__

# public name -> the module that defines it (a subpackage name maps to itself)
_LAZY = {
    "BPDC": "torchrc.optim",
    "HybridIK": "torchrc.hybrid",
    "IntrinsicPlasticity": "torchrc.optim",
    "Reservoir": "torchrc.reservoir",
    "ReservoirIK": "torchrc.models",
    "ToolKinematics": "torchrc.robot",
    "WholeBodyController": "torchrc.robot",
    "data": "torchrc.data",
    "datasets": "torchrc.datasets",
    "errors": "torchrc.errors",
    "load_model": "torchrc.models",
    "load_robot": "torchrc.robot",
    "metrics": "torchrc.metrics",
    "rc": "torchrc.rc",
    "readouts": "torchrc.readouts",
    "tool_tip_error": "torchrc.robot",
}

__all__ = ["BPDC", "HybridIK", "IntrinsicPlasticity", "Reservoir", "ReservoirIK", "ToolKinematics",
           "WholeBodyController", "__version__", "data", "datasets", "errors", "load_model",
           "load_robot", "metrics", "rc", "readouts", "tool_tip_error"]

if TYPE_CHECKING:  # static analysers and IDEs see the real names
    from torchrc import data, datasets, errors, metrics, rc, readouts
    from torchrc.hybrid import HybridIK
    from torchrc.models import ReservoirIK, load_model
    from torchrc.optim import BPDC, IntrinsicPlasticity
    from torchrc.reservoir import Reservoir
    from torchrc.robot import ToolKinematics, WholeBodyController, load_robot, tool_tip_error


def __getattr__(name: str) -> Any:
    """Import a top-level name's module on first access (PEP 562) and cache the name here."""
    target = _LAZY.get(name)
    if target is None:
        raise AttributeError(f"module 'torchrc' has no attribute {name!r}")
    module = importlib.import_module(target)
    value = module if target == f"torchrc.{name}" else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
