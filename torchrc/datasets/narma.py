"""NARMA-n: the nonlinear autoregressive moving-average task (Atiya & Parlos 2000).

With i.i.d. inputs ``u(t) ~ U[0, 0.5]``::

    y(t+1) = 0.3 y(t) + 0.05 y(t) sum_{i=0}^{n-1} y(t-i) + 1.5 u(t-n+1) u(t) + 0.1

(``n = 10`` is NARMA-10; values before ``t = 0`` are 0). Arrays are aligned for a reservoir
that reads ``u(t)`` and must output ``y(t+1)``: row ``t`` of the returned ``y`` is
``y(t+1)``, which depends on inputs up to and including ``u[t]``.
"""

from __future__ import annotations

import numpy as np

from torchrc.datasets._checks import check_finite_series, positive_int

__all__ = ["narma"]


def narma(n: int, order: int = 10, seed: int = 0, washout: int = 200
          ) -> tuple[np.ndarray, np.ndarray]:
    """Generate NARMA-``order`` inputs and targets (see the module docstring).

    ``y(t+1) = 0.3 y(t) + 0.05 y(t) sum_{i=0}^{n-1} y(t-i) + 1.5 u(t-n+1) u(t) + 0.1`` with
    ``u(t) ~ U[0, 0.5]``.

    Parameters
    ----------
    n : int
        Number of samples returned.
    order : int
        The order of the task (``>= 2``; 10 is NARMA-10).
    seed : int
        Seed of ``numpy.random.default_rng`` for the inputs.
    washout : int
        Initial samples (the zero start) generated and dropped (>= 0).

    Returns
    -------
    u : numpy.ndarray
        ``(n, 1)`` float64 inputs.
    y : numpy.ndarray
        ``(n, 1)`` float64 targets; row ``t`` is ``y(t+1)``.

    Raises
    ------
    DataError
        A bad ``n``, ``order`` or ``washout``, or a diverging (non-finite) series.
    """
    n = positive_int(n, "n")
    order = positive_int(order, "order", 2)
    washout = positive_int(washout, "washout", 0)
    N = n + washout
    u = np.random.default_rng(seed).uniform(0.0, 0.5, N)
    y = np.zeros(N + 1)  # y[t] = y(t); y[0] = 0
    for t in range(N):
        s = y[max(0, t - order + 1): t + 1].sum()
        u_lag = u[t - order + 1] if t - order + 1 >= 0 else 0.0
        y[t + 1] = 0.3 * y[t] + 0.05 * y[t] * s + 1.5 * u_lag * u[t] + 0.1
    check_finite_series(y, f"narma (order {order})")
    return u[washout:, None].copy(), y[washout + 1:, None].copy()
