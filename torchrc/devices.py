"""``check_device``: a clear error for a device this machine does not have (every layer uses it)."""

from __future__ import annotations

import torch

__all__ = ["check_device"]


def check_device(device) -> None:
    """``ValueError`` when ``device`` names an accelerator this machine does not have.

    ``None``, a callable or a dict (Lightning's ``map_location`` forms) pass through unchecked.
    """
    if device is None or callable(device) or isinstance(device, dict):
        return
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"unknown device {device!r}: {exc}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {str(device)!r} requested but CUDA is not available on this "
                         "machine (torch.cuda.is_available() is False); use 'cpu'")
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"device {str(device)!r} requested but MPS is not available; use 'cpu'")
