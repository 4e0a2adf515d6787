"""Validating the controller's inputs: per-joint settings, tensors, target sequences.

Shapes and the errors they raise are documented per function; every error names the argument.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import torch

from torchrc.robot.errors import UnknownNameError
from torchrc.robot.kinematics import real_tensor
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["per_joint", "prepare_sequence", "robot_tensor"]


def per_joint(names: Sequence[str], value: dict | TensorLike | None, defaults: dict,
              fill: float, what: str) -> torch.Tensor:
    """A per-joint quantity in the order of ``names``.

    Parameters
    ----------
    names : sequence of str
        The joints (n).
    value : dict, TensorLike or None
        None (``defaults`` by joint name, ``fill`` for the others), a dict name -> value (the
        others from ``defaults``/``fill``) or a sequence/tensor of shape (n,).
    defaults : dict
        Joint name -> default value.
    fill : float
        The value of a joint without a default.
    what : str
        The quantity's name, for the error messages.

    Returns
    -------
    Tensor, shape (n,)
        float64, on the CPU.

    Raises
    ------
    UnknownNameError
        A dict naming a joint not in ``names``.
    ValueError
        A sequence of the wrong shape.
    """
    names = list(names)
    if value is None:
        return torch.tensor([float(defaults.get(n, fill)) for n in names], dtype=torch.float64)
    if isinstance(value, dict):
        unknown = set(value) - set(names)
        if unknown:
            raise UnknownNameError(f"{what}: unknown joints {sorted(unknown)}; joints are {names}")
        return torch.tensor([float(value.get(n, defaults.get(n, fill))) for n in names],
                            dtype=torch.float64)
    t = torch.as_tensor(value, dtype=torch.float64).cpu()
    if t.shape != (len(names),):
        raise ValueError(f"{what} must have shape ({len(names)},), got {tuple(t.shape)}")
    return t.clone()


def robot_tensor(robot: ToolKinematics, x: TensorLike, name: str) -> torch.Tensor:
    """``x`` as a tensor in the robot's dtype and device.

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    x : TensorLike
        The values.
    name : str
        Their name, for the error message.

    Returns
    -------
    Tensor
        ``x`` in ``robot.dtype`` on ``robot.device``.

    Raises
    ------
    ValueError
        A non-numeric dtype or NaN/inf.
    """
    if not isinstance(x, torch.Tensor):
        x = real_tensor(x, name, robot.dtype)
    if not (x.is_floating_point() or x.dtype in (torch.int32, torch.int64)):
        raise ValueError(f"{name} must be a float tensor, got dtype {x.dtype}")
    x = x.to(dtype=robot.dtype, device=robot.device)
    if not torch.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or inf")
    return x


def prepare_sequence(robot: ToolKinematics, targets: TensorLike, offsets: TensorLike
                     ) -> tuple[torch.Tensor, torch.Tensor, bool]:
    """Validated targets and offsets of a sequence, batched.

    Parameters
    ----------
    robot : ToolKinematics
        The robot (dtype and device).
    targets : TensorLike, shape (T, 2, 3) or (B, T, 2, 3)
        Targets (m), T >= 1.
    offsets : TensorLike
        (2, 3) or (T, 2, 3) for unbatched targets; (2, 3), (B, 2, 3) or (B, T, 2, 3) for
        batched ones (m).

    Returns
    -------
    targets : Tensor, shape (B, T, 2, 3)
        B = 1 for unbatched input.
    offsets : Tensor, shape (B, T, 2, 3)
        Contiguous.
    batched : bool
        Whether the input was batched.

    Raises
    ------
    ValueError
        Wrong shapes, an empty sequence, or non-finite values.
    """
    x = robot_tensor(robot, targets, "targets")
    if x.ndim not in (3, 4) or x.shape[-2:] != (2, 3):
        raise ValueError(f"targets must have shape (T, 2, 3) or (B, T, 2, 3), got {tuple(x.shape)}")
    batched = x.ndim == 4
    if not batched:
        x = x.unsqueeze(0)
    B, T = x.shape[:2]
    if T == 0:
        raise ValueError("targets is empty: need at least one sample (T >= 1)")
    d = robot_tensor(robot, offsets, "offsets")
    if d.shape == (2, 3):
        d = d.expand(B, T, 2, 3)
    elif batched and d.shape == (B, 2, 3):
        d = d.unsqueeze(1).expand(B, T, 2, 3)
    elif not batched and d.shape == (T, 2, 3):
        d = d.unsqueeze(0)
    elif batched and d.shape == (B, T, 2, 3):
        pass
    else:
        want = "(2, 3), (B, 2, 3) or (B, T, 2, 3)" if batched else "(2, 3) or (T, 2, 3)"
        raise ValueError(f"offsets must have shape {want} for targets {tuple(x.shape)}, "
                         f"got {tuple(d.shape)}")
    return x, d.contiguous(), batched
