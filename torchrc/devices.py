"""``check_device``: a clear error for a device this machine does not have (every layer uses it)."""

from __future__ import annotations

import torch

__all__ = ["check_device"]


def check_device(device: object) -> None:
    """Refuse a device naming an accelerator this machine does not have.

    Parameters
    ----------
    device : torch.device, str, int, callable, dict or None
        ``None``, a callable or a dict (Lightning's ``map_location`` forms) pass unchecked.

    Raises
    ------
    ValueError
        For a device this machine lacks (``"cuda"`` without CUDA) or an unparsable one.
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
