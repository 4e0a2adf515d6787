"""Short-term memory capacity of a reservoir (Jaeger 2001).

Drive the reservoir with i.i.d. uniform input ``u(t) ~ U(-1, 1)``; for every delay
``d = 1..D`` fit a linear readout (ridge) of the states to ``u(t - d)`` on a training part and
measure the squared correlation on a test part::

    MC_d = cov(y_d, u(t - d))^2 / (var(y_d) var(u))        MC = sum_d MC_d   (<= N)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from torchrc.reservoir.network import Reservoir

__all__ = ["memory_capacity"]


@torch.no_grad()
def memory_capacity(net: Reservoir, n: int = 4000, max_delay: int = 100, washout: int = 200,
                    alpha: float = 1e-8, seed: int = 0) -> tuple[float, torch.Tensor]:
    """Memory capacity of a single-input ``torchrc.Reservoir``.

    ``MC_d = cov(y_d, u(t - d))^2 / (var(y_d) var(u))``, ``MC = sum_d MC_d``.

    Parameters
    ----------
    net : Reservoir
        A reservoir with ``n_inputs == 1`` (its state is reset to its ``state_init``).
    n : int
        Length of the driving sequence (after ``washout`` and ``max_delay`` steps, the first
        half trains, the second half tests).
    max_delay : int
        The largest delay ``D``.
    washout : int
        Initial steps dropped.
    alpha : float
        Ridge regularisation of the per-delay readouts.
    seed : int
        Seed of the input.

    Returns
    -------
    mc : float
        The total capacity ``MC``.
    mc_d : torch.Tensor
        ``(D,)`` float64, the per-delay capacities ``MC_d``.

    Raises
    ------
    ValueError
        A reservoir with more than one input, or ``n`` too short for ``washout`` and
        ``max_delay``.
    """
    from torchrc.readouts import Ridge

    if net.n_inputs != 1:
        raise ValueError(f"memory_capacity needs a single-input reservoir, got {net.n_inputs}")
    if not (washout + 2 * max_delay < n):
        raise ValueError(f"n={n} is too short for washout={washout} and max_delay={max_delay}")
    g = torch.Generator().manual_seed(seed)
    u = (torch.rand(n, 1, generator=g, dtype=torch.float64) * 2 - 1).to(net.dtype)
    x = net.run(u, reset=True).to(torch.float64)
    start = washout + max_delay
    half = start + (n - start) // 2
    mc = torch.zeros(max_delay, dtype=torch.float64)
    for d in range(1, max_delay + 1):
        target = u[start - d: n - d].to(torch.float64)
        states = x[start:]
        k = half - start
        ro = Ridge(alpha=alpha).fit(states[:k], target[:k])
        y = ro(states[k:])[:, 0]
        t = target[k:, 0]
        c = torch.stack([y, t])
        cov = torch.cov(c)
        mc[d - 1] = cov[0, 1] ** 2 / (cov[0, 0] * cov[1, 1])
    return float(mc.sum()), mc
