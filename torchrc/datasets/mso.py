"""The multiple superimposed oscillator (MSO) task.

    x(t) = sum_{i=1}^{k} sin(alpha_i t),   t = 0, 1, 2, ...
    alpha = (0.2, 0.311, 0.42, 0.51, 0.63, 0.74, 0.85, 0.97)

(MSO-k uses the first k frequencies; Jaeger & Haas, and the follow-up literature.)
"""

from __future__ import annotations

import numpy as np

from torchrc.datasets._checks import positive_int
from torchrc.errors import DataError

__all__ = ["MSO_FREQUENCIES", "mso"]

MSO_FREQUENCIES = (0.2, 0.311, 0.42, 0.51, 0.63, 0.74, 0.85, 0.97)


def mso(n: int, k: int = 2) -> np.ndarray:
    """Sample MSO-``k``: ``x(t) = sum_{i=1}^{k} sin(alpha_i t)``, ``t = 0, 1, ..., n - 1``.

    Parameters
    ----------
    n : int
        Number of samples.
    k : int
        Number of superimposed frequencies, the first ``k`` of ``MSO_FREQUENCIES``
        (``1 <= k <= 8``).

    Returns
    -------
    numpy.ndarray
        ``(n,)`` float64.

    Raises
    ------
    DataError
        A non-positive ``n`` or ``k`` outside ``[1, 8]``.
    """
    n = positive_int(n, "n")
    if not (1 <= k <= len(MSO_FREQUENCIES)):
        raise DataError(f"k must lie in [1, {len(MSO_FREQUENCIES)}], got {k}")
    t = np.arange(n, dtype=np.float64)
    return np.sin(np.outer(t, MSO_FREQUENCIES[:k])).sum(axis=1)
