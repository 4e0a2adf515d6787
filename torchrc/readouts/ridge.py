"""Ridge regression readout (Tikhonov-regularised least squares), closed form.

With the design matrix ``X = [x, 1]`` ``(n, F + 1)`` (the column of ones only with a bias)::

    [W | b]^T = (X^T X + alpha diag(1, ..., 1, 0))^{-1} X^T Y

(the bias is not regularised). ``fit`` solves it in float64 with ``torch.linalg.solve`` on the
``(F + 1)^2`` normal equations; ``partial_fit`` accumulates ``X^T X`` and ``X^T Y`` over calls
(sequences too long for memory) and re-solves.
"""

from __future__ import annotations

import math

import torch

from torchrc.errors import ReadoutError
from torchrc.readouts.base import Readout, as_rows

__all__ = ["Ridge"]


class Ridge(Readout):
    """Ridge regression readout.

    Parameters
    ----------
    alpha : float
        Regularisation ``alpha >= 0`` (0: ordinary least squares; a singular problem then raises
        ReadoutError).
    bias : bool
        Fit an (unregularised) bias.
    """

    def __init__(self, alpha: float = 1e-6, bias: bool = True) -> None:
        super().__init__(bias)
        if not (math.isfinite(alpha) and alpha >= 0):
            raise ReadoutError(f"alpha must be finite and >= 0, got {alpha}")
        self.alpha = float(alpha)
        self.xtx = self.xty = None

    def _design(self, x: torch.Tensor) -> torch.Tensor:
        x = x.to(torch.float64)
        return torch.cat([x, x.new_ones(x.shape[0], 1)], dim=1) if self.use_bias else x

    def _accumulate(self, x: torch.Tensor, y: torch.Tensor) -> None:
        X = self._design(x)
        y = y.to(torch.float64)
        if self.xtx is None:
            self.xtx, self.xty = X.T @ X, X.T @ y
        else:
            if self.xtx.shape[0] != X.shape[1] or self.xty.shape[1] != y.shape[1]:
                raise ReadoutError("partial_fit data do not match the shapes accumulated so far")
            self.xtx += X.T @ X
            self.xty += X.T @ y

    def _solve(self) -> None:
        F1 = self.xtx.shape[0]
        reg = torch.full((F1,), self.alpha, dtype=torch.float64)
        if self.use_bias:
            reg[-1] = 0.0
        A = self.xtx + torch.diag(reg)
        try:
            sol = torch.linalg.solve(A, self.xty)
        except RuntimeError as exc:  # torch.linalg.LinAlgError is a RuntimeError
            raise ReadoutError(f"the ridge problem is singular (alpha={self.alpha}): raise alpha "
                               "or check for constant or repeated states") from exc
        if not torch.isfinite(sol).all() or (self.alpha == 0 and
                                             torch.linalg.cond(A) > 1e15):  # fmt: skip
            raise ReadoutError(f"the ridge problem is singular (alpha={self.alpha}): raise alpha "
                               "or check for constant or repeated states")
        F = F1 - 1 if self.use_bias else F1
        self._init(F, sol.shape[1])
        self.weight = sol[:F].T.contiguous()
        if self.use_bias:
            self.bias = sol[F].contiguous()

    def fit(self, states, targets, washout: int = 0) -> Ridge:
        """Fit on ``states (T, F)``/``(T, B, F)`` and ``targets`` after ``washout`` steps
        (drops anything accumulated before). Returns self."""
        x, y = as_rows(states, targets, washout)
        self.xtx = self.xty = None
        self._accumulate(x, y)
        self._solve()
        return self

    def partial_fit(self, states, targets, washout: int = 0) -> Ridge:
        """Add ``states``/``targets`` to the normal equations and re-solve. Returns self."""
        x, y = as_rows(states, targets, washout)
        self._accumulate(x, y)
        self._solve()
        return self
