"""Forecasting pairs from a series: input ``x(t)``, target ``x(t + horizon)``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from torchrc.datasets._checks import positive_int
from torchrc.errors import DataError

if TYPE_CHECKING:
    import numpy.typing as npt

__all__ = ["to_forecasting"]


def to_forecasting(series: npt.ArrayLike, horizon: int = 1, test_size: int | None = None
                   ) -> tuple[np.ndarray, ...]:
    """Make forecasting pairs ``x = series[:-horizon]``, ``y = series[horizon:]``.

    Parameters
    ----------
    series : numpy.typing.ArrayLike
        ``(T,)`` or ``(T, D)``, finite.
    horizon : int
        Steps ahead of the target (>= 1).
    test_size : int or None
        If given, the last ``test_size`` pairs are split off for testing.

    Returns
    -------
    tuple of numpy.ndarray
        ``(x, y)``, each ``(T - horizon, D)`` float64; with ``test_size``
        ``(x_train, y_train, x_test, y_test)``.

    Raises
    ------
    DataError
        NaN/inf in the series, a series too short, a bad ``horizon``, or a ``test_size`` that
        leaves no training pairs.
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
