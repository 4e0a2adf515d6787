"""Recursive least squares (RLS) readout with a forgetting factor.

For the augmented row ``x~ = [x, 1]`` and target ``d`` (Haykin, Adaptive Filter Theory)::

    pi  = P x~
    k   = pi / (lambda + x~^T pi)
    e   = d - W~ x~                         (a priori error)
    W~ <- W~ + e k^T
    P  <- (P - k pi^T) / lambda             P(0) = I / delta

``lambda`` in (0, 1] forgets old rows (1: none, the exact least-squares solution with ridge
``delta`` after all rows). Every step runs in preallocated buffers (no allocation).
"""

from __future__ import annotations

import math

import torch

from torchrc.errors import ReadoutError
from torchrc.readouts.online import OnlineReadout

__all__ = ["RLS"]


class RLS(OnlineReadout):
    """RLS readout.

    Parameters
    ----------
    forgetting : float
        ``lambda`` in (0, 1].
    delta : float
        ``P(0) = I / delta`` (> 0): the initial regularisation.
    bias : bool
        Learn a bias.
    """

    def __init__(self, forgetting: float = 1.0, delta: float = 1e-6, bias: bool = True) -> None:
        super().__init__(bias)
        if not (0.0 < forgetting <= 1.0):
            raise ReadoutError(f"forgetting must lie in (0, 1], got {forgetting}")
        if not (math.isfinite(delta) and delta > 0):
            raise ReadoutError(f"delta must be finite and > 0, got {delta}")
        self.forgetting, self.delta = float(forgetting), float(delta)
        self.register_buffer("P", None)

    rule = 2

    def _setup(self, n_aug: int, n_outputs: int) -> None:
        self.P = torch.eye(n_aug, dtype=self.dtype) / self.delta
        self._pi = torch.empty(n_aug, dtype=self.dtype)
        self._k = torch.empty(n_aug, dtype=self.dtype)

    def constants(self) -> tuple:
        return (0.0, 0.0, self.forgetting, self.P.numpy(), self._pi.numpy(), self._k.numpy())

    def rule_floats(self) -> tuple[float, float, float]:
        """``(0.0, 0.0, forgetting)``.

        Returns
        -------
        tuple[float, float, float]
            The float constants of the update.
        """
        return (0.0, 0.0, self.forgetting)

    def rule_tensors(self) -> tuple:
        """``(P, pi, k)``.

        Returns
        -------
        tuple
            RLS's matrix and its two row buffers.
        """
        return (self.P, self._pi, self._k)
