"""Echo-state tasks for ``torchrc tune``: an ESN with a ridge readout on a standard series, scored
by its validation NRMSE (a held-out end of the training part; the test part is never read).

A task config (``torchrc/configs/rc/<name>.yaml``, or any YAML with a ``task:`` section)::

    task:
      dataset: mackey_glass         # a torchrc.datasets generator
      args: {n: 6001, tau: 17}      # its arguments
      train: 0.8                    # the first 80 % is the training part, the rest the test part
      validation: 0.25              # the end of the training part that scores a trial
      washout: 500                  # initial steps dropped once (fit)
      dtype: float64
    reservoir: {n_reservoir: 500, spectral_radius: 0.9, leak_rate: 0.3, input_scaling: 1.0,
                bias: 0.0, connectivity: 0.1, readout_inputs: true, seed: 0}   # torchrc.Reservoir
    readout: {alpha: 1.0e-8}        # torchrc.readouts.Ridge

A generator that returns one series ``x (n,)`` is a one-step forecast (``u = x[:-1]``,
``y = x[1:]``); one that returns ``(u, y)`` is used as it is. With ``T`` samples,
``n_train = round(train·T)`` and ``n_val = round(validation·n_train)``: a trial fits the readout
(``torchrc.rc.fit``, one washout) on ``[0, n_train - n_val)`` and predicts
``[n_train - n_val, n_train)`` continuing the state; its value is
``torchrc.metrics.nrmse`` there, mean over the space's seeds (the reservoir's ``seed``).
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

if TYPE_CHECKING:
    from torchrc.reservoir import Reservoir

from torchrc.distributed import trial_stop
from torchrc.errors import SearchSpaceError

__all__ = ["RC_CONFIG_DIR", "is_rc_config", "load_series", "split_sizes", "build_esn",
           "fit_esn", "score_rc"]

#: the packaged echo-state task configs
RC_CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs" / "rc"

_TASK = {"dataset", "args", "train", "validation", "washout", "dtype"}
_DTYPES = {"float64": torch.float64, "float32": torch.float32}


def is_rc_config(cfg: dict) -> bool:
    """Whether a parsed config is an echo-state task (it has a ``task:`` section).

    Parameters
    ----------
    cfg : dict
        A parsed config.

    Returns
    -------
    bool
    """
    return isinstance(cfg, dict) and "task" in cfg


def _task(cfg: dict) -> dict:
    task = cfg.get("task")
    if not isinstance(task, dict) or "dataset" not in task:
        raise SearchSpaceError("an echo-state task config needs task: {dataset: NAME, ...}")
    unknown = set(task) - _TASK
    if unknown:
        raise SearchSpaceError(f"task: unknown key(s) {sorted(unknown)} (allowed: {sorted(_TASK)})")
    for key in ("train", "validation"):
        v = task.get(key, 0.8 if key == "train" else 0.25)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
            raise SearchSpaceError(f"task.{key} must be a fraction in (0, 1), got {v!r}")
    if str(task.get("dtype", "float64")) not in _DTYPES:
        raise SearchSpaceError(f"task.dtype must be one of {sorted(_DTYPES)}")
    return task


def load_series(cfg: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """The task's whole series (training and test part).

    Parameters
    ----------
    cfg : dict
        A task config.

    Returns
    -------
    tuple of torch.Tensor
        ``u (T, R)`` and ``y (T, O)`` in the task's dtype.

    Raises
    ------
    SearchSpaceError
        A malformed ``task:`` section or an unknown dataset.
    """
    import torchrc.datasets as datasets

    task = _task(cfg)
    name = str(task["dataset"])
    if name not in datasets.__all__ or name == "to_forecasting":
        raise SearchSpaceError(f"task.dataset '{name}' is not a torchrc.datasets generator "
                               f"(known: {sorted(set(datasets.__all__) - {'to_forecasting'})})")
    out = getattr(datasets, name)(**(task.get("args") or {}))
    dtype = _DTYPES[str(task.get("dtype", "float64"))]
    if isinstance(out, tuple):
        u, y = (torch.as_tensor(a, dtype=dtype) for a in out)
    else:
        x = torch.as_tensor(out, dtype=dtype)
        u, y = x[:-1], x[1:]
    u, y = (a[:, None] if a.ndim == 1 else a for a in (u, y))
    return u, y


def split_sizes(cfg: dict, total: int) -> tuple[int, int]:
    """The training and validation sizes of a series (module docstring).

    Parameters
    ----------
    cfg : dict
        A task config.
    total : int
        Samples of the whole series.

    Returns
    -------
    tuple of int
        ``(n_train, n_val)``.

    Raises
    ------
    SearchSpaceError
        If the washout leaves no sample to fit, or the validation part is empty.
    """
    task = _task(cfg)
    n_train = int(round(float(task.get("train", 0.8)) * total))
    n_val = int(round(float(task.get("validation", 0.25)) * n_train))
    washout = int(task.get("washout", 0))
    if n_val < 1 or n_train - n_val <= washout:
        raise SearchSpaceError(f"task: {total} samples leave no fit or validation part "
                               f"(train {n_train}, validation {n_val}, washout {washout})")
    return n_train, n_val


def build_esn(cfg: dict, n_inputs: int, n_outputs: int, seed: int | None = None) -> Reservoir:
    """The config's network.

    Parameters
    ----------
    cfg : dict
        A task config (``reservoir:`` are ``torchrc.Reservoir`` keyword arguments).
    n_inputs, n_outputs : int
        Input and output widths.
    seed : int, optional
        Replaces the config's reservoir seed.

    Returns
    -------
    torchrc.Reservoir
    """
    from torchrc import Reservoir

    kw = copy.deepcopy(cfg.get("reservoir") or {})
    if seed is not None:
        kw["seed"] = seed
    return Reservoir(n_inputs, n_outputs, dtype=_DTYPES[str(cfg["task"].get("dtype", "float64"))],
                     **kw)


def fit_esn(cfg: dict, u: torch.Tensor, y: torch.Tensor, seed: int | None = None) -> Reservoir:
    """Build the config's network and fit its ridge readout (the task's washout).

    Parameters
    ----------
    cfg : dict
        A task config.
    u : torch.Tensor, shape (T, R)
        Inputs.
    y : torch.Tensor, shape (T, O)
        Targets.
    seed : int, optional
        Replaces the config's reservoir seed.

    Returns
    -------
    torchrc.Reservoir
        The network with its readout installed; its state continues after ``u``.
    """
    from torchrc.rc import fit
    from torchrc.readouts import Ridge

    net = build_esn(cfg, u.shape[1], y.shape[1], seed)
    fit(net, u, y, readout=Ridge(**(cfg.get("readout") or {})),
        washout=int(cfg["task"].get("washout", 0)), progress=False)
    return net


def score_rc(cfg: dict, seeds: tuple[int, ...] = (0,)) -> dict[str, Any]:
    """A trial of an echo-state task: validation NRMSE for each seed.

    Parameters
    ----------
    cfg : dict
        The trial's task config.
    seeds : tuple of int
        Reservoir seeds; the value is the mean.

    Returns
    -------
    dict
        As ``torchrc.distributed.objective.run_trial``: ``state`` "complete" or "fail" (a
        non-finite NRMSE or a singular ridge problem), ``value``, ``scores``, ``splits``
        (``["validation"]``), ``seconds``, ``message``.
    """
    from torchrc.metrics import nrmse
    from torchrc.rc import predict

    t0 = time.perf_counter()
    u, y = load_series(cfg)
    n_train, n_val = split_sizes(cfg, u.shape[0])
    u, y = u[:n_train], y[:n_train]   # the test part is never used from here on
    a = n_train - n_val
    scores: list[float] = []
    for seed in seeds:
        trial_stop.check()   # a safe point for a trial in the driver's process
        try:
            net = fit_esn(cfg, u[:a], y[:a], seed)
            score = float(nrmse(predict(net, u[a:]), y[a:]))
        except (ValueError, RuntimeError) as exc:   # singular ridge, a radius of inf, ...
            return {"state": "fail", "value": None, "scores": scores, "splits": ["validation"],
                    "seconds": time.perf_counter() - t0, "message": str(exc)[:300]}
        if not math.isfinite(score):
            return {"state": "fail", "value": None, "scores": scores, "splits": ["validation"],
                    "seconds": time.perf_counter() - t0, "message": "non-finite NRMSE"}
        scores.append(score)
    return {"state": "complete", "value": sum(scores) / len(scores), "scores": scores,
            "splits": ["validation"], "seconds": time.perf_counter() - t0, "message": ""}
