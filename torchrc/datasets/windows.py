"""Forecasting pairs from a series: input ``x(t)``, target ``x(t + horizon)``."""

from __future__ import annotations

import numpy as np

from torchrc.datasets._checks import positive_int
from torchrc.errors import DataError

__all__ = ["to_forecasting"]


def to_forecasting(series, horizon: int = 1, test_size: int | None = None):
    """``(x, y)`` with ``x = series[:-horizon]``, ``y = series[horizon:]`` (2-D: ``(T, D)``).

    With ``test_size``: ``(x_train, y_train, x_test, y_test)``, the last ``test_size`` pairs for
    testing. Raises DataError for NaN/inf, a series too short, or a bad horizon.
    """
    s = np.asarray(series, dtype=np.float64)
    if s.ndim == 1:
        s = s[:, None]
    if s.ndim != 2:
        raise DataError(f"series must be (T,) or (T, D), got {s.shape}")
    if not np.isfinite(s).all():
        raise DataError("series contains NaN or inf")
    horizon = positive_int(horizon, "horizon")
    if s.shape[0] <= horizon:
        raise DataError(f"series of length {s.shape[0]} is too short for horizon {horizon}")
    x, y = s[:-horizon], s[horizon:]
    if test_size is None:
        return x, y
    test_size = positive_int(test_size, "test_size")
    if test_size >= x.shape[0]:
        raise DataError(f"test_size={test_size} leaves no training pairs of {x.shape[0]}")
    return x[:-test_size], y[:-test_size], x[-test_size:], y[-test_size:]
