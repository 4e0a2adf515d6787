"""The Mackey–Glass delay differential equation, integrated with RK4 on the delayed system.

    dx/dt = beta x(t - tau) / (1 + x(t - tau)^p) - gamma x(t)

(beta = 0.2, gamma = 0.1, p = 10; tau = 17 is mildly chaotic). Classical RK4 with step ``h``
(``tau / h`` an integer), history ``x(t) = x0`` for ``t <= 0``. The four stages of the step
``t -> t + h`` need the delayed value at ``t - tau``, ``t - tau + h/2`` (twice) and
``t - tau + h``; the first and last are stored grid values, the midpoint is the cubic Hermite
interpolation of the stored solution and its derivative there (4th-order accurate, so the
scheme keeps RK4's order; the delayed term is *not* left unscaled by ``h``). The series is
sampled every ``dt`` time units after dropping ``discard`` time units of transient.
"""

from __future__ import annotations

import numpy as np

from torchrc.datasets._checks import check_finite_series, positive_float, positive_int
from torchrc.errors import DataError
from torchrc.jit import njit

__all__ = ["mackey_glass"]


@njit
def _integrate(n_steps, lag, h, beta, gamma, p, x0):
    x = np.empty(n_steps + lag + 1)
    dx = np.empty(n_steps + lag + 1)
    x[: lag + 1] = x0
    dx[: lag + 1] = 0.0  # constant history (its derivative from the left at t = 0 too)
    f0 = beta * x0 / (1.0 + x0 ** p) - gamma * x0  # the derivative from the right at t = 0
    for i in range(lag, lag + n_steps):
        d0, d1 = x[i - lag], x[i - lag + 1]
        m0 = f0 if i == 2 * lag else dx[i - lag]  # one-sided at the kink t = 0
        # cubic Hermite midpoint of the delayed solution
        dm = 0.5 * (d0 + d1) + h / 8.0 * (m0 - dx[i - lag + 1])
        xi = x[i]
        k1 = beta * d0 / (1.0 + d0 ** p) - gamma * xi
        y = xi + 0.5 * h * k1
        k2 = beta * dm / (1.0 + dm ** p) - gamma * y
        y = xi + 0.5 * h * k2
        k3 = beta * dm / (1.0 + dm ** p) - gamma * y
        y = xi + h * k3
        k4 = beta * d1 / (1.0 + d1 ** p) - gamma * y
        xn = xi + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        x[i + 1] = xn
        dn = x[i + 1 - lag]
        dx[i + 1] = beta * dn / (1.0 + dn ** p) - gamma * xn
    return x[lag:]


def mackey_glass(n: int, tau: float = 17.0, beta: float = 0.2, gamma: float = 0.1,
                 p: float = 10.0, dt: float = 1.0, h: float = 0.1, x0: float = 1.2,
                 discard: float = 1000.0) -> np.ndarray:
    """``n`` samples of the Mackey–Glass series, every ``dt`` time units (float64 ``(n,)``).

    ``dx/dt = beta x(t - tau) / (1 + x(t - tau)^p) - gamma x(t)``.

    Parameters
    ----------
    n : int
        Number of samples.
    tau : float
        The delay.
    beta : float
        The gain of the delayed term.
    gamma : float
        The decay rate.
    p : float
        The exponent of the delayed term.
    dt : float
        Sampling interval (a multiple of ``h``).
    h : float
        RK4 step (``tau / h`` must be an integer).
    x0 : float
        Constant history for ``t <= 0``.
    discard : float
        Time units of initial transient dropped (>= 0).

    Returns
    -------
    numpy.ndarray
        ``(n,)`` float64.

    Raises
    ------
    DataError
        A non-positive ``n``, ``tau``, ``h`` or ``dt``, a negative ``discard``, ``tau`` or
        ``dt`` not a multiple of ``h``, or a non-finite series.
    """
    n = positive_int(n, "n")
    tau, h, dt = positive_float(tau, "tau"), positive_float(h, "h"), positive_float(dt, "dt")
    if discard < 0:
        raise DataError(f"discard must be >= 0, got {discard}")
    lag, sub, skip = round(tau / h), round(dt / h), round(discard / h)
    if abs(lag * h - tau) > 1e-9 * tau or abs(sub * h - dt) > 1e-9 * dt:
        raise DataError(f"tau={tau} and dt={dt} must be multiples of the step h={h}")
    total = skip + sub * (n - 1)
    x = _integrate(total, lag, h, float(beta), float(gamma), float(p), float(x0))
    return check_finite_series(x[skip::sub][:n].copy(), "mackey_glass")
