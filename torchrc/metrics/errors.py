"""Error measures of predicted series: RMSE, NRMSE, R^2, NRMSE84.

For predictions ``p`` and targets ``d`` of shape ``(T,)`` or ``(T, O)`` (time first)::

    rmse(p, d)   = sqrt(mean_t,o (p - d)^2)
    nrmse(p, d)  = rmse(p, d) / std(d)        (std over all entries, population, ddof = 0)
    r2(p, d)     = 1 - sum (p - d)^2 / sum (d - mean d)^2
    nrmse84      = |p[83] - d[83]| / std(series)  averaged over free runs (Jaeger & Haas 2004)

The NRMSE84 of Jaeger & Haas (Science 2004): over ``R`` independent free runs, each started
after a teacher-forced warm-up, the prediction 84 steps ahead ``p_r(84)`` against the truth
``d_r(84)``: ``sqrt(mean_r (p_r(84) - d_r(84))^2) / std(signal)``. ``nrmse84`` takes the
``(R, >= 84)`` free-run predictions and truths and the signal's std.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from torchrc.errors import DataError

if TYPE_CHECKING:
    from torchrc.types import TensorLike

__all__ = ["nrmse", "nrmse84", "r2", "rmse"]


def _pair(pred, target) -> tuple[torch.Tensor, torch.Tensor]:
    p = torch.as_tensor(np.asarray(pred, dtype=np.float64) if not isinstance(pred, torch.Tensor)
                        else pred).to(torch.float64)  # fmt: skip
    d = torch.as_tensor(np.asarray(target, dtype=np.float64)
                        if not isinstance(target, torch.Tensor) else target).to(torch.float64)
    if p.shape != d.shape:
        raise DataError(f"pred and target shapes differ: {tuple(p.shape)} vs {tuple(d.shape)}")
    if p.numel() == 0:
        raise DataError("pred and target are empty")
    if not (torch.isfinite(p).all() and torch.isfinite(d).all()):
        raise DataError("pred or target contains NaN or inf")
    return p, d


def rmse(pred: TensorLike, target: TensorLike) -> float:
    """Root-mean-square error over all entries, ``sqrt(mean (p - d)^2)``.

    Parameters
    ----------
    pred : TensorLike
        Predictions ``(T,)`` or ``(T, O)``.
    target : TensorLike
        Targets, the same shape as ``pred``.

    Returns
    -------
    float
        The RMSE (computed in float64).

    Raises
    ------
    DataError
        Shapes that differ, empty inputs, or NaN/inf in either.
    """
    p, d = _pair(pred, target)
    return float((p - d).square().mean().sqrt())


def nrmse(pred: TensorLike, target: TensorLike) -> float:
    """RMSE divided by the (population) standard deviation of ``target``, ``rmse / std(d)``.

    Parameters
    ----------
    pred : TensorLike
        Predictions ``(T,)`` or ``(T, O)``.
    target : TensorLike
        Targets, the same shape as ``pred``.

    Returns
    -------
    float
        The NRMSE (computed in float64).

    Raises
    ------
    DataError
        Shapes that differ, empty inputs, or NaN/inf in either. A constant target (std 0).
    """
    p, d = _pair(pred, target)
    sd = float(d.std(correction=0))
    if sd == 0:
        raise DataError("target is constant: its std is 0, the NRMSE is undefined")
    return float((p - d).square().mean().sqrt()) / sd


def r2(pred: TensorLike, target: TensorLike) -> float:
    """Coefficient of determination ``1 - SS_res / SS_tot``.

    ``SS_res = sum (p - d)^2``, ``SS_tot = sum (d - mean d)^2``.

    Parameters
    ----------
    pred : TensorLike
        Predictions ``(T,)`` or ``(T, O)``.
    target : TensorLike
        Targets, the same shape as ``pred``.

    Returns
    -------
    float
        R^2 (computed in float64).

    Raises
    ------
    DataError
        Shapes that differ, empty inputs, or NaN/inf in either. A constant target (``SS_tot = 0``).
    """
    p, d = _pair(pred, target)
    ss_tot = float((d - d.mean()).square().sum())
    if ss_tot == 0:
        raise DataError("target is constant: R^2 is undefined")
    return 1.0 - float((p - d).square().sum()) / ss_tot


def nrmse84(free_runs: TensorLike, truths: TensorLike, signal_std: float, horizon: int = 84
            ) -> float:
    """NRMSE of the ``horizon``-th free-run step over ``R`` runs (Jaeger & Haas 2004).

    ``sqrt(mean_r (p_r(h) - d_r(h))^2) / signal_std``.

    Parameters
    ----------
    free_runs : TensorLike
        ``(R, >= horizon)`` free-run predictions (step 1 at index 0).
    truths : TensorLike
        ``(R, >= horizon)`` true continuations, aligned with ``free_runs``.
    signal_std : float
        Standard deviation of the whole signal (the normaliser), finite and > 0.
    horizon : int
        The step scored (84 in Jaeger & Haas).

    Returns
    -------
    float
        The NRMSE at step ``horizon``.

    Raises
    ------
    DataError
        Shapes that differ or are not ``(R, >= horizon)``, NaN/inf, or a bad ``signal_std``.
    """
    p, d = _pair(free_runs, truths)
    if p.ndim != 2 or p.shape[1] < horizon:
        raise DataError(f"free runs must be (R, >= {horizon}), got {tuple(p.shape)}")
    if not (signal_std > 0 and np.isfinite(signal_std)):
        raise DataError(f"signal_std must be finite and > 0, got {signal_std}")
    e = p[:, horizon - 1] - d[:, horizon - 1]
    return float(e.square().mean().sqrt()) / float(signal_std)
