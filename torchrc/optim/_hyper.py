"""Per-network hyper-parameters of the learning rules (shared by BPDC and IP).

A stacked ``Reservoir`` holds ``K`` independent networks; a rule's
constant (BPDC ``eps``, IP ``mu``) or learning-rate multiplier (``lr_scale``) may be one float for
all of them or one value per network (a hyper-parameter grid trained in one batched run). In the
optimizer's ``param_groups`` such a value is stored as a float or a tuple of ``K`` floats (plain
data, so ``state_dict()`` round-trips).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

__all__ = ["all_finite", "column", "per_network", "values"]


def all_finite(t: torch.Tensor) -> bool:
    """Whether every element of ``t`` is finite (numpy on CPU: cheaper than two torch ops)."""
    if t.device.type == "cpu" and t.dtype in (torch.float32, torch.float64):
        return bool(np.isfinite(t.detach().numpy()).all())
    return bool(torch.isfinite(t).all())


def per_network(name: str, value, K: int, lo: float, hi: float, *, open_lo: bool = False):
    """Validate a float or K floats in ``[lo, hi]`` (``(lo, hi)`` with ``open_lo``/finite hi).

    Returns a float, or a tuple of ``K`` floats for a sequence (a 1-element sequence for ``K > 1``
    is an error: say the one value as a float).
    """
    if isinstance(value, torch.Tensor):
        value = value.tolist()
    if isinstance(value, Sequence) and not isinstance(value, str):
        vals = tuple(float(v) for v in value)
        if len(vals) != K:
            raise ValueError(f"{name} needs one value per network ({K}), got {len(vals)}")
    else:
        vals = (float(value),)
    for v in vals:
        ok = (lo < v if open_lo else lo <= v) and v <= hi and math.isfinite(v)
        if not ok:
            bracket = "(" if open_lo else "["
            raise ValueError(f"{name} must be finite and in {bracket}{lo}, {hi}], got {v}")
    return vals if isinstance(value, Sequence) and not isinstance(value, str) else vals[0]


def values(value, K: int) -> list[float]:
    """The K per-network floats of a float-or-tuple hyper-parameter."""
    return list(value) if isinstance(value, tuple) else [float(value)] * K


def column(value, like: torch.Tensor, cache: dict, key: str) -> torch.Tensor:
    """A tuple hyper-parameter as a ``(K, 1, 1)`` tensor like ``like`` (cached in ``cache``)."""
    k = (key, value, like.dtype, like.device)
    t = cache.get(k)
    if t is None:
        if len(cache) > 16:
            cache.clear()
        t = cache[k] = torch.tensor(value, dtype=like.dtype, device=like.device).view(-1, 1, 1)
    return t
