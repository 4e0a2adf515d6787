"""The readout interface: ``y = W x + b`` with ``W (O, F)``, ``b (O,)``, fitted on states.

States ``x`` are ``(T, F)`` or ``(T, B, F)`` (B sequences, time first), targets ``(T, O)`` /
``(T, B, O)`` (or ``(T,)`` for one output). ``washout`` drops the first steps of every sequence
(the initial transient). Every readout holds float64 parameters by default and returns
predictions in the states' dtype.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from torchrc.errors import ReadoutError
from torchrc.types import TensorLike

__all__ = ["Readout", "as_rows"]


def _tensor(v, name: str) -> torch.Tensor:
    if isinstance(v, torch.Tensor):
        return v.detach()
    try:
        return torch.as_tensor(np.asarray(v, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise ReadoutError(f"{name} must be a float tensor or array, got {type(v).__name__}"
                           ) from exc


def as_rows(states: TensorLike, targets: TensorLike, washout: int = 0
            ) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """States and targets as rows ``(n, F)``, ``(n, O)`` after dropping ``washout`` steps.

    Parameters
    ----------
    states : (T, F) or (T, B, F)
        Reservoir states (time first).
    targets : (T, O), (T, B, O), or (T,) / (T, B) for one output
        Desired outputs, aligned with ``states``.
    washout : int
        Steps dropped at the start of every sequence (>= 0, < T).

    Returns
    -------
    x : (n, F) tensor
    y : (n, O) tensor
        ``n = (T - washout) * B`` rows.

    Raises
    ------
    ReadoutError
        Mismatched shapes, a bad or too long ``washout``, NaN/inf in either.
    """
    x, y = _tensor(states, "states"), _tensor(targets, "targets")
    if isinstance(washout, bool) or not isinstance(washout, (int, np.integer)) or washout < 0:
        raise ReadoutError(f"washout must be an int >= 0, got {washout!r}")
    if x.ndim not in (2, 3):
        raise ReadoutError(f"states must be (T, F) or (T, B, F), got {tuple(x.shape)}")
    if y.ndim == x.ndim - 1:
        y = y.unsqueeze(-1)
    if y.ndim != x.ndim or y.shape[:-1] != x.shape[:-1]:
        raise ReadoutError(f"targets {tuple(y.shape)} do not match states {tuple(x.shape)} "
                           "(same time and batch dimensions)")
    T = x.shape[0]
    if washout >= T:
        raise ReadoutError(f"washout={washout} leaves nothing of a sequence of length {T}")
    x, y = x[washout:], y[washout:]
    x, y = x.reshape(-1, x.shape[-1]), y.reshape(-1, y.shape[-1])
    if not torch.isfinite(x).all():
        raise ReadoutError("states contain NaN or inf")
    if not torch.isfinite(y).all():
        raise ReadoutError("targets contain NaN or inf")
    return x, y


class Readout(nn.Module):
    """Base of every readout: ``weight (O, F)``, ``bias (O,)`` or None, ``forward``.

    Parameters are created on the first ``fit``/``partial_fit`` (``F``, ``O`` from the data).
    Subclasses implement ``fit`` and ``partial_fit``.
    """

    weight: torch.Tensor | None
    bias: torch.Tensor | None

    def __init__(self, use_bias: bool = True, dtype: torch.dtype = torch.float64) -> None:
        super().__init__()
        self.use_bias = bool(use_bias)
        self.dtype = dtype
        self.register_buffer("weight", None)
        self.register_buffer("bias", None)

    @property
    def fitted(self) -> bool:
        """Whether the readout has parameters (after the first ``fit`` / ``partial_fit``)."""
        return self.weight is not None

    def _init(self, n_features: int, n_outputs: int) -> None:
        if self.weight is None:
            self.weight = torch.zeros(n_outputs, n_features, dtype=self.dtype)
            self.bias = torch.zeros(n_outputs, dtype=self.dtype) if self.use_bias else None
        elif tuple(self.weight.shape) != (n_outputs, n_features):
            raise ReadoutError(f"this readout maps {self.weight.shape[1]} features to "
                               f"{self.weight.shape[0]} outputs, got {n_features} -> {n_outputs}")

    def forward(self, states: TensorLike) -> torch.Tensor:
        """``states (..., F) -> (..., O)``: ``x W^T + b`` (in the states' dtype)."""
        if self.weight is None:
            raise ReadoutError("readout is not fitted: call fit() or partial_fit() first")
        x = _tensor(states, "states")
        if x.shape[-1] != self.weight.shape[1]:
            raise ReadoutError(f"states have {x.shape[-1]} features, the readout "
                               f"{self.weight.shape[1]}")
        y = x.to(self.dtype) @ self.weight.T
        if self.bias is not None:
            y = y + self.bias
        return y.to(x.dtype) if x.is_floating_point() else y

    def fit(self, states: TensorLike, targets: TensorLike,
            washout: int = 0) -> Readout:  # pragma: no cover - abstract
        """Fit on a whole series (what was learnt before is dropped).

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
        Readout
            ``self``, fitted.
        """
        raise NotImplementedError

    def partial_fit(self, states: TensorLike,
                    targets: TensorLike) -> Readout:  # pragma: no cover - abstract
        """Learn from more data, keeping what was learnt before.

        Parameters
        ----------
        states : (F,), (n, F) or (T, B, F)
            Reservoir states.
        targets : like ``states`` with ``O`` for ``F``
            Desired outputs.

        Returns
        -------
        Readout
            ``self``, updated.
        """
        raise NotImplementedError
