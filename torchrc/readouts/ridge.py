"""Ridge regression readout (Tikhonov-regularised least squares), closed form.

With the states ``x`` ``(n, F)``, targets ``Y`` ``(n, O)`` and an unregularised bias::

    W^T = (Xc^T Xc + alpha I)^{-1} Xc^T Yc,     b = mean(Y) - W mean(x)

where ``Xc``, ``Yc`` are the centred data (without a bias: ``Xc = x``, ``Yc = Y``, no means).
Centring before forming the normal equations keeps them well conditioned (a constant offset of
the states would otherwise enter ``X^T X`` squared). ``fit`` solves them in float64 by Cholesky
(``torch.linalg.solve`` where that fails); ``partial_fit`` accumulates the means and centred
co-moments over calls (Chan et al.'s pairwise update: each batch is centred on its own mean,
then merged), so a long series in pieces gives the same solution as one ``fit``.
"""

from __future__ import annotations

import math

import torch

from torchrc.errors import ReadoutError
from torchrc.readouts.base import Readout, as_rows
from torchrc.types import TensorLike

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
        self.xtx = self.xty = self.mx = self.my = None
        self.n = 0

    def _accumulate(self, x: torch.Tensor, y: torch.Tensor) -> None:
        x, y = x.to(torch.float64), y.to(torch.float64)
        n = x.shape[0]
        if self.use_bias:
            mx, my = x.mean(0), y.mean(0)
            xc, yc = x - mx, y - my
        else:
            mx, my = x.new_zeros(x.shape[1]), y.new_zeros(y.shape[1])
            xc, yc = x, y
        cxx, cxy = xc.T @ xc, xc.T @ yc
        if self.xtx is None:
            self.n, self.mx, self.my, self.xtx, self.xty = n, mx, my, cxx, cxy
            return
        if self.xtx.shape[0] != x.shape[1] or self.xty.shape[1] != y.shape[1]:
            raise ReadoutError("partial_fit data do not match the shapes accumulated so far")
        if self.use_bias:  # merge two centred batches
            N = self.n + n
            dx, dy = mx - self.mx, my - self.my
            f = self.n * n / N
            self.xtx += cxx + f * torch.outer(dx, dx)
            self.xty += cxy + f * torch.outer(dx, dy)
            self.mx = self.mx + dx * (n / N)
            self.my = self.my + dy * (n / N)
            self.n = N
        else:
            self.xtx += cxx
            self.xty += cxy
            self.n += n

    def _solve(self) -> None:
        F = self.xtx.shape[0]
        A = self.xtx + self.alpha * torch.eye(F, dtype=torch.float64)
        L, info = torch.linalg.cholesky_ex(A)
        if int(info) == 0:
            sol = torch.cholesky_solve(self.xty, L)
        else:
            try:
                sol = torch.linalg.solve(A, self.xty)
            except RuntimeError as exc:  # torch.linalg.LinAlgError is a RuntimeError
                raise ReadoutError(f"the ridge problem is singular (alpha={self.alpha}): raise "
                                   "alpha or check for constant or repeated states") from exc
        if not torch.isfinite(sol).all() or (self.alpha == 0 and
                                             torch.linalg.cond(A) > 1e15):  # fmt: skip
            raise ReadoutError(f"the ridge problem is singular (alpha={self.alpha}): raise alpha "
                               "or check for constant or repeated states")
        self._init(F, sol.shape[1])
        self.weight = sol.T.contiguous()
        if self.use_bias:
            self.bias = (self.my - self.weight @ self.mx).contiguous()

    def fit(self, states: TensorLike, targets: TensorLike, washout: int = 0) -> Ridge:
        """Fit on a series, dropping anything accumulated before.

        Parameters
        ----------
        states : (T, F) or (T, B, F)
            Reservoir states, time first.
        targets : (T, O) or (T, B, O)
            Desired outputs.
        washout : int
            Steps dropped at the start of every sequence.

        Returns
        -------
        Ridge
            ``self``, fitted.

        Raises
        ------
        ReadoutError
            Bad shapes, NaN/inf, ``washout >= T``, a singular problem.
        """
        x, y = as_rows(states, targets, washout)
        self.xtx = self.xty = self.mx = self.my = None
        self._accumulate(x, y)
        self._solve()
        return self

    def partial_fit(self, states: TensorLike, targets: TensorLike, washout: int = 0) -> Ridge:
        """Add a batch to the (centred) normal equations and re-solve.

        Parameters
        ----------
        states : (T, F) or (T, B, F)
            Reservoir states, time first.
        targets : (T, O) or (T, B, O)
            Desired outputs.
        washout : int
            Steps of this batch dropped at the start of every sequence.

        Returns
        -------
        Ridge
            ``self``, updated.
        """
        x, y = as_rows(states, targets, washout)
        self._accumulate(x, y)
        self._solve()
        return self
