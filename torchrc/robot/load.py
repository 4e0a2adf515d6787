"""``load_robot``: a shipped robot by name, or any URDF with two wrist links."""

from __future__ import annotations

from pathlib import Path

import torch

from torchrc.robot.errors import UnknownNameError
from torchrc.robot.kinematics import ToolKinematics
from torchrc.robots import KNOWN, urdf_path

__all__ = ["load_robot"]


def load_robot(name_or_path: str | Path = "asimo", left_tip: str | None = None,
               right_tip: str | None = None, *, joint_names=None, dtype=torch.float64,
               device="cpu", exact_origins: bool = False) -> ToolKinematics:
    """Load a robot's tool-tip kinematics.

    ``load_robot("asimo")`` loads the shipped ASIMO-like 15-DOF humanoid;
    ``load_robot("path/to.urdf", left_tip=..., right_tip=...)`` any URDF with two wrist links.
    Raises ``KeyError`` for an unknown robot name or tip link, ``FileNotFoundError`` for a missing
    file, ``ValueError`` for a malformed URDF. ``exact_origins``: see ``ToolKinematics``.
    """
    s = str(name_or_path)
    if s in KNOWN:
        path = urdf_path(s)
        lt, rt = KNOWN[s]
        left_tip, right_tip = left_tip or lt, right_tip or rt
    else:
        path = Path(s)
        if path.suffix.lower() != ".urdf" and not path.exists():
            raise UnknownNameError(f"unknown robot '{s}'; shipped robots are {sorted(KNOWN)} "
                           "(or pass a path to a .urdf file)")
        if left_tip is None or right_tip is None:
            raise ValueError(f"loading {path} needs left_tip= and right_tip= (wrist link names)")
    return ToolKinematics(path, left_tip, right_tip, joint_names=joint_names, dtype=dtype,
                          device=device, exact_origins=exact_origins)
