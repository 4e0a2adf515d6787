"""Shared machinery of the online readouts (RLS, LMS, BPDC): one row at a time, no allocation.

:class:`OnlineReadout` keeps the augmented input ``x~ = [x, 1]`` (with a bias) and the error in
preallocated buffers and the weights as one ``(O, F + 1)`` matrix ``W~ = [W | b]``, whose
``weight``/``bias`` are views. Subclasses implement :meth:`_update` for one row.
"""

from __future__ import annotations

import torch

from torchrc.errors import ReadoutError
from torchrc.readouts.base import Readout, as_rows

__all__ = ["OnlineReadout"]


class OnlineReadout(Readout):
    """Base of the online readouts (see the module docstring)."""

    def __init__(self, bias: bool = True) -> None:
        super().__init__(bias)
        self.register_buffer("w_aug", None)
        self._x = self._e = None

    def _init(self, n_features: int, n_outputs: int) -> None:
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

    def _setup(self, n_aug: int, n_outputs: int) -> None:
        """Allocate the rule's state (called once)."""

    def _update(self, x: torch.Tensor, d: torch.Tensor) -> None:  # pragma: no cover
        raise NotImplementedError

    def _load_row(self, x: torch.Tensor, d: torch.Tensor) -> None:
        xb, e = self._x, self._e
        xb[: x.shape[0]].copy_(x)
        torch.mv(self.w_aug, xb, out=e)
        torch.sub(d, e, out=e)  # e = d - y (before the update)

    @torch.no_grad()
    def partial_fit(self, states, targets) -> OnlineReadout:
        """Update on one row ``states (F,)``, ``targets (O,)`` (or rows ``(n, F)``, in order).

        Returns self; :attr:`error` holds ``d - y`` of the last row before its update.
        """
        if isinstance(states, torch.Tensor) and states.ndim == 1:
            d = targets if isinstance(targets, torch.Tensor) else torch.as_tensor(targets)
            d = d.reshape(-1).to(self.dtype)
            x = states.detach().to(self.dtype)
            if not (torch.isfinite(x).all() and torch.isfinite(d).all()):
                raise ReadoutError("states or targets contain NaN or inf")
            self._init(x.shape[0], d.shape[0])
            self._load_row(x, d)
            self._update()
            return self
        x, d = as_rows(states, targets)
        x, d = x.to(self.dtype), d.to(self.dtype)
        self._init(x.shape[1], d.shape[1])
        for t in range(x.shape[0]):
            self._load_row(x[t], d[t])
            self._update()
        return self

    def fit(self, states, targets, washout: int = 0, epochs: int = 1) -> OnlineReadout:
        """Online passes over ``states``/``targets`` after ``washout`` (``epochs`` of them, each
        sequence in time order). Returns self."""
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
