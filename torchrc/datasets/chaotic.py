"""Chaotic systems: Lorenz and Rössler (RK4), the Hénon map.

    Lorenz:   x' = sigma (y - x),  y' = x (rho - z) - y,  z' = x y - beta z
    Rössler:  x' = -y - z,         y' = x + a y,          z' = b + z (x - c)
    Hénon:    x(k+1) = 1 - a x(k)^2 + y(k),   y(k+1) = b x(k)

The flows are integrated with classical RK4 at step ``h`` and sampled every ``dt`` (a multiple
of ``h``) after ``discard`` time units; the map is iterated after ``discard`` iterations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from torchrc.datasets._checks import check_finite_series, positive_float, positive_int
from torchrc.errors import DataError
from torchrc.jit import njit

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = ["henon", "lorenz", "rossler"]


@njit
def _f(system, s0, s1, s2, p0, p1, p2):
    if system == 0:  # Lorenz
        return p0 * (s1 - s0), s0 * (p1 - s2) - s1, s0 * s1 - p2 * s2
    return -s1 - s2, s0 + p0 * s1, p1 + s2 * (s0 - p2)  # Rössler


@njit
def _rk4(_f, system, s0, p, h, n_steps, sub, skip):  # _f: the compiled vector field
    n_out = (n_steps - skip) // sub + 1
    out = np.empty((n_out, 3))
    x, y, z = s0[0], s0[1], s0[2]
    p0, p1, p2 = p[0], p[1], p[2]
    j = 0
    for i in range(n_steps + 1):
        if i >= skip and (i - skip) % sub == 0:
            out[j, 0], out[j, 1], out[j, 2] = x, y, z
            j += 1
        if i == n_steps:
            break
        a1, b1, c1 = _f(system, x, y, z, p0, p1, p2)
        a2, b2, c2 = _f(system, x + 0.5 * h * a1, y + 0.5 * h * b1, z + 0.5 * h * c1, p0, p1, p2)
        a3, b3, c3 = _f(system, x + 0.5 * h * a2, y + 0.5 * h * b2, z + 0.5 * h * c2, p0, p1, p2)
        a4, b4, c4 = _f(system, x + h * a3, y + h * b3, z + h * c3, p0, p1, p2)
        x = x + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        y = y + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        z = z + h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    return out


def _flow(system: int, name: str, n, params, x0, dt, h, discard) -> np.ndarray:
    n = positive_int(n, "n")
    dt, h = positive_float(dt, "dt"), positive_float(h, "h")
    if discard < 0:
        raise DataError(f"discard must be >= 0, got {discard}")
    sub, skip = round(dt / h), round(discard / h)
    if abs(sub * h - dt) > 1e-9 * dt:
        raise DataError(f"dt={dt} must be a multiple of the step h={h}")
    s0 = np.asarray(x0, dtype=np.float64)
    if s0.shape != (3,) or not np.isfinite(s0).all():
        raise DataError(f"x0 must be 3 finite numbers, got {x0!r}")
    out = _rk4(_f.compiled(), system, s0, np.asarray(params, dtype=np.float64), h, skip + sub * (n - 1), sub,
               skip)  # fmt: skip
    return check_finite_series(out[:n], name)


def lorenz(n: int, sigma: float = 10.0, rho: float = 28.0, beta: float = 8.0 / 3.0,
           x0: Sequence[float] = (1.0, 1.0, 1.0), dt: float = 0.01, h: float = 0.01,
           discard: float = 10.0) -> np.ndarray:
    """Sample the Lorenz system, integrated with RK4.

    ``x' = sigma (y - x)``, ``y' = x (rho - z) - y``, ``z' = x y - beta z``.

    Parameters
    ----------
    n : int
        Number of samples.
    sigma : float
        The parameter sigma.
    rho : float
        The parameter rho.
    beta : float
        The parameter beta.
    x0 : Sequence[float]
        Initial state ``(x, y, z)``, 3 finite numbers.
    dt : float
        Sampling interval (a multiple of ``h``).
    h : float
        RK4 step.
    discard : float
        Time units of initial transient dropped (>= 0).

    Returns
    -------
    numpy.ndarray
        ``(n, 3)`` float64, the columns ``x, y, z``.

    Raises
    ------
    DataError
        A non-positive ``n``, ``dt`` or ``h``, a negative ``discard``, ``dt`` not a multiple of
        ``h``, a bad ``x0``, or a non-finite series.
    """
    return _flow(0, "lorenz", n, (sigma, rho, beta), x0, dt, h, discard)


def rossler(n: int, a: float = 0.2, b: float = 0.2, c: float = 5.7,
            x0: Sequence[float] = (1.0, 1.0, 1.0), dt: float = 0.05, h: float = 0.01,
            discard: float = 50.0) -> np.ndarray:
    """Sample the Rössler system, integrated with RK4.

    ``x' = -y - z``, ``y' = x + a y``, ``z' = b + z (x - c)``.

    Parameters
    ----------
    n : int
        Number of samples.
    a : float
        The parameter a.
    b : float
        The parameter b.
    c : float
        The parameter c.
    x0 : Sequence[float]
        Initial state ``(x, y, z)``, 3 finite numbers.
    dt : float
        Sampling interval (a multiple of ``h``).
    h : float
        RK4 step.
    discard : float
        Time units of initial transient dropped (>= 0).

    Returns
    -------
    numpy.ndarray
        ``(n, 3)`` float64, the columns ``x, y, z``.

    Raises
    ------
    DataError
        As for ``lorenz``.
    """
    return _flow(1, "rossler", n, (a, b, c), x0, dt, h, discard)


def henon(n: int, a: float = 1.4, b: float = 0.3, x0: Sequence[float] = (0.0, 0.0),
          discard: int = 100) -> np.ndarray:
    """Iterate the Hénon map ``x(k+1) = 1 - a x(k)^2 + y(k)``, ``y(k+1) = b x(k)``.

    Parameters
    ----------
    n : int
        Number of iterates returned.
    a : float
        The parameter a.
    b : float
        The parameter b.
    x0 : Sequence[float]
        Initial point ``(x, y)``.
    discard : int
        Iterations dropped before the first returned one (>= 0).

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` float64, the columns ``x, y``.

    Raises
    ------
    DataError
        A non-positive ``n``, a negative ``discard``, or a diverging (non-finite) orbit.
    """
    n = positive_int(n, "n")
    discard = positive_int(discard, "discard", 0)
    x, y = (float(v) for v in x0)
    out = np.empty((n, 2))
    for i in range(discard + n):
        if i >= discard:
            out[i - discard] = x, y
        x, y = 1.0 - a * x * x + y, b * x
    return check_finite_series(out, "henon")
