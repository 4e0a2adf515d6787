"""Scale-out: hyper-parameter search (Optuna) and independent jobs on Ray.

``torchrc tune`` (``tune``) searches a config's space (``torchrc/configs/search/*.yaml``,
``.space``) on validation inside the training data (``.holdout``: the interpolating
hold-out or a left-out training tool; ``.rc_task``: an echo-state task's validation NRMSE);
``torchrc reproduce --workers K`` /
``--address ADDR`` maps its trainings through ``make_executor``. Ray and Optuna come with the
extra ``torchrc[distributed]`` and are imported only when used: importing this package imports
neither.
"""

from __future__ import annotations

import importlib

__all__ = ["make_executor", "SerialExecutor", "RayExecutor", "tune", "TuneResult", "load_space",
           "SearchSpace"]

_WHERE = {"make_executor": "executor", "SerialExecutor": "executor", "RayExecutor": "executor",
          "tune": "study", "TuneResult": "study", "load_space": "space", "SearchSpace": "space"}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"torchrc.distributed.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'torchrc.distributed' has no attribute '{name}'")
