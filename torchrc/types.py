"""Type aliases of the public API (annotations only)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Union

import torch

if TYPE_CHECKING:
    import numpy.typing as npt

__all__ = ["Device", "TensorLike"]

#: A tensor, or anything ``torch.as_tensor`` accepts (a NumPy array, nested sequences of numbers).
TensorLike = Union[torch.Tensor, "npt.ArrayLike"]  # noqa: UP007 (a string member)
#: A device: a ``torch.device`` or its name (``"cpu"``, ``"cuda:0"``).
Device = torch.device | str
