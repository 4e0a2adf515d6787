"""Shared machinery of the online readouts (RLS, LMS, BPDC): one row at a time, no allocation.

``OnlineReadout`` keeps the augmented input ``x~ = [x, 1]`` (with a bias) and the error in
preallocated buffers and the weights as one ``(O, F + 1)`` matrix ``W~ = [W | b]``, whose
``weight``/``bias`` are views. Every row is one call of the native update
``torchrc.readouts.kernels.readout_update`` on numpy views of these buffers (the rule's code
and constants come from the subclass: ``rule``, ``constants``).
"""

from __future__ import annotations

import numpy as np
import torch

from torchrc.errors import ReadoutError
from torchrc.readouts.base import Readout, as_rows
from torchrc.readouts.kernels import readout_update
from torchrc.types import TensorLike

__all__ = ["OnlineReadout"]

_NONE2 = np.empty((0, 0))
_NONE1 = np.empty(0)


class OnlineReadout(Readout):
    """Base of the online readouts (see the module docstring)."""

    #: The rule's code in ``readout_update`` (0 LMS, 1 BPDC, 2 RLS).
    rule: int = 0

    def __init__(self, bias: bool = True) -> None:
        super().__init__(bias)
        self.register_buffer("w_aug", None)
        self._x = self._e = None

    def prepare(self, n_features: int, n_outputs: int) -> None:
        """Create the weights (zeros) and buffers, once.

        Parameters
        ----------
        n_features : int
            ``F``, the width of a state row.
        n_outputs : int
            ``O``.

        Raises
        ------
        ReadoutError
            A later call with other sizes.
        """
        if self.w_aug is None:
            F1 = n_features + int(self.use_bias)
            self.w_aug = torch.zeros(n_outputs, F1, dtype=self.dtype)
            self.weight = self.w_aug[:, :n_features]
            self.bias = self.w_aug[:, n_features] if self.use_bias else None
            self._setup(F1, n_outputs)
        elif tuple(self.weight.shape) != (n_outputs, n_features):
            raise ReadoutError(f"this readout maps {self.weight.shape[1]} features to "
                               f"{self.weight.shape[0]} outputs, got {n_features} -> {n_outputs}")
        if self._x is None:
            F1 = self.w_aug.shape[1]
            self._x = torch.ones(F1, dtype=self.dtype)
            self._e = torch.empty(n_outputs, dtype=self.dtype)
            self._d = torch.empty(n_outputs, dtype=self.dtype)
            self._np = (self._x.numpy(), self._d.numpy(), self._e.numpy())

    _init = prepare  # the name Readout.forward's callers use

    def _setup(self, n_aug: int, n_outputs: int) -> None:
        """Allocate the rule's state (called once)."""

    def constants(self) -> tuple:
        """``(lr, eps, forgetting, P, pi, k)`` for the native update (numpy; empty arrays for
        the rules without a matrix)."""
        return (0.0, 0.0, 1.0, _NONE2, _NONE1, _NONE1)

    def kernel_args(self) -> tuple:
        """``(w_aug, x~, d, e, rule, lr, eps, forgetting, P, pi, k)`` as numpy views (after
        ``prepare``): the arguments of ``readout_update``
        with ``x~``/``d`` the buffers to fill (``x~``'s last entry is the bias's 1)."""
        x, d, e = self._np
        return (self.w_aug.numpy(), x, d, e, self.rule) + self.constants()

    def _row(self, x: np.ndarray, d: np.ndarray, args: tuple) -> None:
        args[1][: x.shape[0]] = x
        args[2][:] = d
        readout_update(*args)

    @torch.no_grad()
    def partial_fit(self, states: TensorLike, targets: TensorLike) -> OnlineReadout:
        """Update on one row, or on rows in order.

        Parameters
        ----------
        states : (F,) or (n, F)
            State rows.
        targets : (O,) or (n, O)
            Desired outputs.

        Returns
        -------
        OnlineReadout
            ``self``; ``error`` holds ``d - y`` of the last row before its update.
        """
        if isinstance(states, torch.Tensor) and states.ndim == 1:
            x = states.detach().to(self.dtype).numpy()
            d = (targets.detach() if isinstance(targets, torch.Tensor)
                 else torch.as_tensor(targets)).to(self.dtype).reshape(-1).numpy()  # fmt: skip
            if not (np.isfinite(x).all() and np.isfinite(d).all()):
                raise ReadoutError("states or targets contain NaN or inf")
            self.prepare(x.shape[0], d.shape[0])
            self._row(x, d, self.kernel_args())
            return self
        x, d = as_rows(states, targets)
        x, d = x.to(self.dtype).numpy(), d.to(self.dtype).numpy()
        self.prepare(x.shape[1], d.shape[1])
        args = self.kernel_args()
        for t in range(x.shape[0]):
            self._row(x[t], d[t], args)
        return self

    def fit(self, states: TensorLike, targets: TensorLike, washout: int = 0,
            epochs: int = 1) -> OnlineReadout:  # fmt: skip
        """Online passes over a series (each sequence in time order).

        Parameters
        ----------
        states : (T, F) or (T, B, F)
            Reservoir states, time first.
        targets : (T, O) or (T, B, O)
            Desired outputs.
        washout : int
            Steps dropped at the start of every sequence.
        epochs : int
            Passes over the data (>= 1).

        Returns
        -------
        OnlineReadout
            ``self``, updated.
        """
        if epochs < 1:
            raise ReadoutError(f"epochs must be >= 1, got {epochs}")
        x, d = as_rows(states, targets, washout)
        for _ in range(epochs):
            self.partial_fit(x, d)
        return self

    @property
    def error(self) -> torch.Tensor | None:
        """``d - y`` of the last row, before its update."""
        return self._e
