"""Exponential learning-rate decay from a start to an end value (Table I), for any scheduler.

The paper decays both learning rates exponentially from their start to their end value over all
learning steps: ``lr(n) = start * gamma ** n`` with ``gamma = (end / start) ** (1 / (S - 1))`` for
step ``n = 0 .. S-1``. With ``torch.optim.lr_scheduler.ExponentialLR(opt, decay_gamma(...))``
stepped after every learning step (what ``torchrc.reservoir.online`` does), or as a
``LambdaLR`` factor with ``decay_factor``.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["decay_factor", "decay_gamma"]


def decay_gamma(start: float, end: float, n_steps: int) -> float:
    """Per-step factor of an exponential decay from ``start`` (step 0) to ``end`` (last step).

    Parameters
    ----------
    start, end : float
        First and last learning rate (> 0).
    n_steps : int
        Number of steps of the decay.

    Returns
    -------
    float
        ``gamma = (end / start) ** (1 / (n_steps - 1))`` (1 for ``n_steps <= 1``).

    Raises
    ------
    ValueError
        A learning rate <= 0.
    """
    if start <= 0 or end <= 0:
        raise ValueError(
            f"learning rates must be > 0 for an exponential decay, got {start} -> {end}"
        )
    return 1.0 if n_steps <= 1 else (end / start) ** (1.0 / (n_steps - 1))


def decay_factor(start: float, end: float | None, n_steps: int) -> Callable[[int], float]:
    """``LambdaLR`` factor of the same decay.

    Parameters
    ----------
    start : float
        First learning rate.
    end : float or None
        Last learning rate; None: no decay.
    n_steps : int
        Number of steps of the decay.

    Returns
    -------
    callable
        ``e -> gamma ** min(e, n_steps - 1)`` (constant 1 when ``end`` is None or
        ``n_steps <= 1``).
    """
    if end is None or n_steps <= 1:
        return lambda e: 1.0
    g = decay_gamma(start, end, n_steps)
    return lambda e: g ** min(e, n_steps - 1)
