"""The network input layout and its statistics (paper section III).

The network input at time t is ``u(t) = [o_left, o_right, e_left, e_right] in R^12``: the two
tool-tip offsets (wrist frames W) then the two tool-tip targets (world frame), metres.

    as_inputs(targets (T, 2, 3), offsets (T, 2, 3) or (2, 3)) -> u (T, 12)
    split_inputs(u (T, 12)) -> targets, offsets
    offset_segments(u) -> runs of constant offsets (the training offsets of a served sequence)
    column_stats(x (T, W)) -> mean, std (the one normalisation rule of the project)
"""

from __future__ import annotations

import numpy as np
import torch

from torchrc.types import Device, TensorLike

__all__ = ["as_inputs", "split_inputs", "offset_segments", "column_stats", "STD_FLOOR"]


def _as_tensor(x, name: str, dtype, device) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        t = x
    else:
        try:
            t = torch.as_tensor(np.asarray(x, dtype=np.float64))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be a float tensor or array, got {type(x).__name__}") from exc
    if not (t.is_floating_point() or t.dtype in (torch.int32, torch.int64)):
        raise ValueError(f"{name} must be a float tensor or array, got dtype {t.dtype}")
    t = t.to(dtype=dtype, device=device)
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf")
    return t


def as_inputs(targets: TensorLike, offsets: TensorLike, *, dtype: torch.dtype = torch.float32,
              device: Device | None = None) -> torch.Tensor:  # fmt: skip
    """Validate targets and offsets and build the network input sequence.

    Parameters
    ----------
    targets : TensorLike, shape (T, 2, 3)
        [left, right] tool-tip targets ``e`` (m); any float dtype or array-like.
    offsets : TensorLike, shape (T, 2, 3) or (2, 3)
        Tool offsets ``o`` (m), a (2, 3) broadcast over T.
    dtype : torch.dtype, default torch.float32
        The result's dtype.
    device : torch.device or str, optional
        The result's device (default: the targets' for a tensor, else the CPU).

    Returns
    -------
    torch.Tensor, shape (T, 12)
        ``u = [o_left, o_right, e_left, e_right]``.

    Raises
    ------
    ValueError
        For a wrong shape or NaN/inf.
    """
    e = _as_tensor(targets, "targets", dtype, device)
    o = _as_tensor(offsets, "offsets", dtype, device)
    if e.ndim != 3 or e.shape[1:] != (2, 3):
        raise ValueError(f"targets must have shape (T, 2, 3), got {tuple(e.shape)}")
    if e.shape[0] == 0:
        raise ValueError("targets is empty: need at least one sample (T >= 1)")
    if o.shape == (2, 3):
        o = o.expand(e.shape[0], 2, 3)
    elif o.ndim != 3 or o.shape[1:] != (2, 3) or o.shape[0] != e.shape[0]:
        raise ValueError(
            f"offsets must have shape (2, 3) or (T, 2, 3) with T={e.shape[0]}, got {tuple(o.shape)}"
        )
    return torch.cat([o.reshape(-1, 6), e.reshape(-1, 6)], dim=-1)


def split_inputs(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of ``as_inputs``.

    Parameters
    ----------
    u : torch.Tensor, shape (T, 12)
        Network inputs.

    Returns
    -------
    tuple of torch.Tensor
        Targets (T, 2, 3) and offsets (T, 2, 3).
    """
    if u.ndim != 2 or u.shape[-1] != 12:
        raise ValueError(f"u must have shape (T, 12), got {tuple(u.shape)}")
    return u[:, 6:].reshape(-1, 2, 3), u[:, :6].reshape(-1, 2, 3)


def offset_segments(u: torch.Tensor) -> list[slice]:
    """Runs of constant tool-tip offsets: the training offsets of a served sequence.

    Parameters
    ----------
    u : torch.Tensor, shape (T, 12)
        Network inputs.

    Returns
    -------
    list of slice
        One slice of the samples per run, in order.
    """
    o = u[:, :6]
    change = (o[1:] != o[:-1]).any(dim=1).nonzero().flatten().tolist()
    bounds = [0] + [c + 1 for c in change] + [u.shape[0]]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


#: Columns that vary less than this (e.g. the fixed left tool-tip offset) get std 1, so
#: ``(x - mean) / std`` maps a constant training column to 0 instead of dividing by 0.
STD_FLOOR = 1e-6


def column_stats(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-column mean and population standard deviation, a std below ``STD_FLOOR`` set to 1.

    The one normalisation rule of the project (data module, reservoir encoding, baselines).

    Parameters
    ----------
    x : torch.Tensor, shape (T, W)
        Samples in rows.

    Returns
    -------
    tuple of torch.Tensor
        Mean (W,) and std (W,).
    """
    mean = x.mean(dim=0)
    std = x.std(dim=0, unbiased=False)
    return mean, torch.where(std < STD_FLOOR, torch.ones_like(std), std)
