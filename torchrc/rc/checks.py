"""Argument checks of the training helpers: series, washout (each error names the problem)."""

from __future__ import annotations

import numpy as np
import torch

from torchrc.errors import DataError
from torchrc.types import TensorLike

__all__ = ["as_series", "check_washout"]


def as_series(v: TensorLike, name: str, width: int | None = None) -> torch.Tensor:
    """``v`` as a float64 tensor ``(T, W)`` (a ``(T,)`` series becomes ``(T, 1)``).

    Parameters
    ----------
    v : (T,) or (T, W)
        A series (tensor, array or nested sequence).
    name : str
        Its name in error messages.
    width : int, optional
        The required ``W``.

    Returns
    -------
    torch.Tensor
        (T, W) float64.

    Raises
    ------
    DataError
        A non-numeric value, another number of dimensions, a width other than ``width``, an
        empty series or NaN/inf (with the first bad step).
    """
    try:
        t = torch.as_tensor(v.detach() if isinstance(v, torch.Tensor) else np.asarray(v),
                            dtype=torch.float64)  # fmt: skip
    except (TypeError, ValueError, RuntimeError) as exc:
        raise DataError(f"{name} must be a numeric array or tensor, got {type(v).__name__}"
                        ) from exc
    if t.ndim == 1:
        t = t.unsqueeze(1)
    if t.ndim != 2:
        raise DataError(f"{name} must be a series (T,) or (T, W), got shape {tuple(t.shape)}")
    if t.shape[0] == 0:
        raise DataError(f"{name} is empty")
    if width is not None and t.shape[1] != width:
        raise DataError(f"{name} must have {width} columns, got shape {tuple(t.shape)}")
    bad = ~torch.isfinite(t)
    if bad.any():
        step = int(bad.any(dim=1).nonzero()[0, 0])
        raise DataError(f"{name} contains NaN or inf (first at step {step})")
    return t


def check_washout(washout: int, length: int, name: str = "washout") -> int:
    """``washout`` as an int in ``[0, length)``.

    Parameters
    ----------
    washout : int
        Steps to drop.
    length : int
        Length of the series.
    name : str
        Its name in error messages.

    Returns
    -------
    int
        ``washout``.

    Raises
    ------
    DataError
        Not an int, negative, or ``>= length``.
    """
    if isinstance(washout, bool) or not isinstance(washout, (int, np.integer)) or washout < 0:
        raise DataError(f"{name} must be an int >= 0, got {washout!r}")
    if washout >= length:
        raise DataError(f"{name}={washout} leaves nothing of a series of length {length}")
    return int(washout)
