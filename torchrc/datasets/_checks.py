"""Argument checks shared by the dataset generators."""

from __future__ import annotations

import math

import numpy as np

from torchrc.errors import DataError

__all__ = ["check_finite_series", "positive_int", "positive_float"]


def positive_int(v, name: str, minimum: int = 1) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise DataError(f"{name} must be an int >= {minimum}, got {v!r}")
    return int(v)


def positive_float(v, name: str) -> float:
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise DataError(f"{name} must be finite and > 0, got {v}")
    return v


def check_finite_series(x: np.ndarray, what: str) -> np.ndarray:
    if not np.isfinite(x).all():
        raise DataError(f"{what} diverged (non-finite values): check its parameters")
    return x
