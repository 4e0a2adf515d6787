"""Tool-tip offsets of the paper (Table II) and the offset sweeps of Fig. 7.

All offsets are ``(2, 3)`` tensors [left, right] in the wrist frames W (x along the forearm, out
of the hand; metres). Only the right hand's offset varies; the left one is fixed at
``LEFT_OFFSET = (0.05, 0, 0)``, the palm centre.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import torch

from torchrc.types import TensorLike

__all__ = [
    "DEFAULT_OFFSET",
    "LEFT_OFFSET",
    "OFFSET_DIRECTIONS",
    "TEST_OFFSETS",
    "TRAIN_OFFSETS",
    "offset",
    "sweep_offset",
    "sweep_offsets",
]

#: The left tool tip's fixed offset (Table II caption).
LEFT_OFFSET = (0.05, 0.0, 0.0)
#: The default (palm-centre) offset of the right hand.
DEFAULT_OFFSET = (0.05, 0.0, 0.0)

_TRAIN_RIGHT = {
    "default": (0.05, 0.0, 0.0),
    "x-off": (0.10, 0.0, 0.0),
    "y-off": (0.05, 0.05, 0.0),
    "z-off": (0.05, 0.0, 0.05),
}
_TEST_RIGHT = {
    "x-test": (0.15, 0.0, 0.0),
    "y-test": (0.05, 0.10, 0.0),
    "z-test": (0.05, 0.0, 0.10),
}

#: Directions Δ of the tool-length sweep (Fig. 7); used normalised, Δ/|Δ|.
OFFSET_DIRECTIONS = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
    "xyz": (1 / 3, 1 / 3, 1 / 3),
}


def offset(right: TensorLike, left: TensorLike = LEFT_OFFSET,
           dtype: torch.dtype = torch.float64) -> torch.Tensor:  # fmt: skip
    """Tool offsets [left, right] from a right-hand offset.

    Parameters
    ----------
    right : TensorLike, shape (3,)
        The right tool's offset (m).
    left : TensorLike, shape (3,), default LEFT_OFFSET
        The left tool's offset (m; fixed in the paper).
    dtype : torch.dtype, default torch.float64
        The result's dtype.

    Returns
    -------
    torch.Tensor, shape (2, 3)
        [left, right].

    Raises
    ------
    ValueError
        For another shape, or NaN/inf.
    """
    r = torch.as_tensor(right, dtype=dtype)
    lft = torch.as_tensor(left, dtype=dtype)
    if r.shape != (3,) or lft.shape != (3,):
        raise ValueError(f"right and left offsets must have shape (3,), got {tuple(r.shape)}, "
                         f"{tuple(lft.shape)}")
    if not (torch.isfinite(r).all() and torch.isfinite(lft).all()):
        raise ValueError("offset contains NaN or inf")
    return torch.stack([lft, r])


#: Table II, training offsets: name -> (2, 3) [left, right], in order default, x-off, y-off, z-off.
TRAIN_OFFSETS: dict[str, torch.Tensor] = {k: offset(v) for k, v in _TRAIN_RIGHT.items()}
#: Table II, test offsets: name -> (2, 3) [left, right].
TEST_OFFSETS: dict[str, torch.Tensor] = {k: offset(v) for k, v in _TEST_RIGHT.items()}


def sweep_offset(direction: str | TensorLike, length: float,
                 dtype: torch.dtype = torch.float64, *, default: TensorLike = DEFAULT_OFFSET,
                 left: TensorLike = LEFT_OFFSET) -> torch.Tensor:  # fmt: skip
    """Fig. 7: the right offset ``default + length · Δ/|Δ|``.

    (The paper prints the default as (0.5; 0; 0): a typo for Table II's (0.05, 0, 0).)

    Parameters
    ----------
    direction : str or TensorLike
        A name of ``OFFSET_DIRECTIONS`` ("x", "y", "z", "xyz") or a 3-vector Δ.
    length : float
        How far along Δ (m).
    dtype : torch.dtype, default torch.float64
        The result's dtype.
    default : TensorLike, shape (3,), default DEFAULT_OFFSET
        The right default offset (a robot's scaled one).
    left : TensorLike, shape (3,), default LEFT_OFFSET
        The left offset.

    Returns
    -------
    torch.Tensor, shape (2, 3)
        [left, right].

    Raises
    ------
    KeyError
        For an unknown direction name.
    ValueError
        For a Δ that is not a finite non-zero 3-vector, or a negative or non-finite length.
    """
    if isinstance(direction, str):
        if direction not in OFFSET_DIRECTIONS:
            raise KeyError(f"unknown offset direction '{direction}'; known: "
                           f"{sorted(OFFSET_DIRECTIONS)} or a 3-vector")
        direction = OFFSET_DIRECTIONS[direction]
    delta = torch.as_tensor(direction, dtype=dtype)
    if delta.shape != (3,) or not torch.isfinite(delta).all():
        raise ValueError(f"direction must be a finite 3-vector, got {direction!r}")
    norm = torch.linalg.vector_norm(delta)
    if norm == 0:
        raise ValueError("direction must be non-zero")
    if not math.isfinite(length) or length < 0:
        raise ValueError(f"length must be finite and >= 0, got {length}")
    return offset(torch.as_tensor(default, dtype=dtype) + length * delta / norm, left=left,
                  dtype=dtype)


def sweep_offsets(direction: str | TensorLike, lengths: Iterable[float],
                  dtype: torch.dtype = torch.float64) -> torch.Tensor:  # fmt: skip
    """Several ``sweep_offset`` offsets at once.

    Parameters
    ----------
    direction : str or TensorLike
        As ``sweep_offset`` takes it.
    lengths : iterable of float
        The L lengths (m).
    dtype : torch.dtype, default torch.float64
        The result's dtype.

    Returns
    -------
    torch.Tensor, shape (L, 2, 3)
        [left, right] per length.
    """
    return torch.stack([sweep_offset(direction, float(v), dtype) for v in lengths])
