"""Joint limits in a model's output dtype, rounded inwards.

A float64 limit rounded to the nearest float32 can lie *outside* the float64 range (by up to half
a float32 ulp, ~6e-8 rad at 1 rad), so a float32 prediction clamped to ``upper.float()`` could
still exceed the robot's true limit. ``inward_limits`` rounds each limit towards the inside of
its interval instead: ``lower`` up, ``upper`` down (``torch.nextafter`` where the nearest value
was outside), so ``lower64 <= lo <= hi <= upper64`` holds exactly for every joint.
"""

from __future__ import annotations

import torch

__all__ = ["inward_limits"]


def inward_limits(lower: torch.Tensor, upper: torch.Tensor,
                  dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """The same joint limits in ``dtype``, rounded inwards (module docstring).

    Parameters
    ----------
    lower, upper : Tensor, shape (n,)
        The limits.
    dtype : torch.dtype
        The dtype to express them in.

    Returns
    -------
    lower, upper : Tensor, shape (n,)
        In ``dtype``; never outside the given limits (an interval narrower than one ulp becomes
        a single value).
    """
    lower, upper = torch.as_tensor(lower), torch.as_tensor(upper)
    if torch.finfo(dtype).bits >= torch.finfo(lower.dtype).bits:
        return lower.to(dtype), upper.to(dtype)
    wide = lower.dtype
    lo, hi = lower.to(dtype), upper.to(dtype)
    up, down = torch.tensor(float("inf"), dtype=dtype), torch.tensor(float("-inf"), dtype=dtype)
    lo = torch.where(lo.to(wide) < lower, torch.nextafter(lo, up), lo)
    hi = torch.where(hi.to(wide) > upper, torch.nextafter(hi, down), hi)
    return lo, torch.maximum(hi, lo)  # an interval narrower than one ulp: a single value
