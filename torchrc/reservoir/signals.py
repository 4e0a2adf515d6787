"""Validation and shapes of the signals a reservoir consumes and returns.

A per-step signal of width ``W`` is ``(W,)`` (unbatched), ``(B, W)`` (a batch shared by all
networks) or, for a stacked reservoir of ``K`` networks, ``(K, B, W)``; sequences add a leading
time dimension ``T``. Internally every signal is ``(K, B, W)``.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["as_signal", "batch_of", "public_shape"]


def as_signal(v, name: str, width: int, max_ndim: int, like: torch.Tensor,
              finite: bool = True) -> torch.Tensor:  # fmt: skip
    """``v`` as a tensor of ``like``'s dtype and device with shape ``(..., width)``.

    Raises ValueError for non-numeric input, a wrong shape (last dim ``width``, at most
    ``max_ndim`` dims) or, with ``finite``, NaN/inf.
    """
    if not isinstance(v, torch.Tensor):
        try:
            v = torch.as_tensor(np.asarray(v, dtype=np.float64))
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"{name} must be a float tensor or array, got {type(v).__name__}"
            ) from exc
    if v.ndim < 1 or v.ndim > max_ndim or v.shape[-1] != width:
        raise ValueError(
            f"{name} must have shape (..., {width}) with at most {max_ndim} dims "
            f"(last dim = {width}), got {tuple(v.shape)}"
        )
    if v.dtype != like.dtype or v.device != like.device:
        v = v.to(dtype=like.dtype, device=like.device)
    if not finite:  # the caller checks (e.g. the compiled kernel, while encoding)
        return v
    if v.device.type == "cpu" and v.dtype in (torch.float32, torch.float64):
        ok = np.isfinite(v.detach().numpy()).all()  # cheaper than two torch ops
    else:
        ok = torch.isfinite(v).all()
    if not ok:
        raise ValueError(f"{name} contains NaN or inf")
    return v


def batch_of(v: torch.Tensor, name: str, per_step_ndim: int, stacked: bool, n_networks: int) -> int:
    """Batch size of a per-step signal of ``per_step_ndim`` dims: (W,), (B, W), (K, B, W)."""
    if per_step_ndim == 3:
        if not stacked:
            raise ValueError(f"{name}: a (K, B, W) signal needs a stacked Reservoir (seeds=...)")
        if v.shape[-3] != n_networks:
            raise ValueError(
                f"{name}: network dimension {v.shape[-3]} != number of networks {n_networks}"
            )
    return 1 if per_step_ndim == 1 else v.shape[-2]


def public_shape(out: torch.Tensor, unbatched: bool, stacked: bool) -> torch.Tensor:
    """(..., K, B, O) -> public shape: drop K for a single network, B for unbatched input."""
    if unbatched:
        if stacked:
            return out.select(-2, 0)
        return out.view(out.shape[-1]) if out.ndim == 3 else out[..., 0, 0, :]
    return out if stacked else out.select(-3, 0)
