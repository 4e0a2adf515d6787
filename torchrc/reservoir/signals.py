"""Validation and shapes of the signals a reservoir consumes and returns.

A per-step signal of width ``W`` is ``(W,)`` (unbatched), ``(B, W)`` (a batch shared by all
networks) or, for a stacked reservoir of ``K`` networks, ``(K, B, W)``; sequences add a leading
time dimension ``T``. Internally every signal is ``(K, B, W)``.
"""

from __future__ import annotations

import numpy as np
import torch

from torchrc.types import TensorLike

__all__ = ["as_signal", "batch_of", "public_shape"]


def as_signal(v: TensorLike, name: str, width: int, max_ndim: int, like: torch.Tensor,
              finite: bool = True) -> torch.Tensor:  # fmt: skip
    """``v`` as a tensor of ``like``'s dtype and device with shape ``(..., width)``.

    Parameters
    ----------
    v : (..., width)
        A tensor, array or nested sequence.
    name : str
        Its name in error messages.
    width : int
        The required last dimension.
    max_ndim : int
        The most dimensions allowed.
    like : torch.Tensor
        Gives dtype and device.
    finite : bool
        Refuse NaN/inf (False: the caller checks).

    Returns
    -------
    torch.Tensor
        ``v`` (converted only where needed).

    Raises
    ------
    ValueError
        Non-numeric input, a wrong shape or, with ``finite``, NaN/inf.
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
    """Batch size of a per-step signal: (W,), (B, W), (K, B, W).

    Parameters
    ----------
    v : torch.Tensor
        The signal (a sequence's may have a leading time dimension).
    name : str
        Its name in error messages.
    per_step_ndim : int
        Dimensions of one step of it (1, 2 or 3).
    stacked : bool
        Whether the reservoir is stacked (only then is a ``K`` dimension allowed).
    n_networks : int
        ``K``.

    Returns
    -------
    int
        ``B`` (1 for an unbatched signal).

    Raises
    ------
    ValueError
        A ``K`` dimension on a single network, or one of the wrong size.
    """
    if per_step_ndim == 3:
        if not stacked:
            raise ValueError(f"{name}: a (K, B, W) signal needs a stacked Reservoir (seeds=...)")
        if v.shape[-3] != n_networks:
            raise ValueError(
                f"{name}: network dimension {v.shape[-3]} != number of networks {n_networks}"
            )
    return 1 if per_step_ndim == 1 else v.shape[-2]


def public_shape(out: torch.Tensor, unbatched: bool, stacked: bool) -> torch.Tensor:
    """The public shape of an internal signal: K dropped for a single network, B for
    unbatched input.

    Parameters
    ----------
    out : (..., K, B, O) tensor
        Internal signal.
    unbatched : bool
        The input had no batch dimension (B = 1 is dropped).
    stacked : bool
        The reservoir is stacked (K is kept).

    Returns
    -------
    torch.Tensor
        A view of ``out``.
    """
    if unbatched:
        if stacked:
            return out.select(-2, 0)
        return out.view(out.shape[-1]) if out.ndim == 3 else out[..., 0, 0, :]
    return out if stacked else out.select(-3, 0)
