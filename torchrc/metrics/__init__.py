"""Metrics of reservoir computing: errors, memory capacity, spectral radius.

    torchrc.metrics.nrmse(pred, target)                # root-mean-square error / std(target)
    torchrc.metrics.memory_capacity(net, n=4000, max_delay=100)

Files: ``errors`` (RMSE, NRMSE, R^2, NRMSE84), ``memory`` (memory capacity), ``spectral``
(spectral radius, effective spectral radius of a leaky reservoir).
"""

from torchrc.metrics.errors import nrmse, nrmse84, r2, rmse
from torchrc.metrics.memory import memory_capacity
from torchrc.metrics.spectral import effective_spectral_radius, spectral_radius

__all__ = ["effective_spectral_radius", "memory_capacity", "nrmse", "nrmse84", "r2", "rmse",
           "spectral_radius"]
