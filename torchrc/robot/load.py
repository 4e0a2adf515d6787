"""``load_robot``: a shipped robot by name, or any URDF with two wrist links."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch

from torchrc.robot.description import load_description, shipped_robots
from torchrc.robot.errors import UnknownNameError
from torchrc.robot.kinematics import ToolKinematics
from torchrc.types import Device

__all__ = ["load_robot", "robot_identity", "robot_spec"]


def _is_description(s: str) -> bool:
    return s in shipped_robots() or s.lower().endswith((".yaml", ".yml")) or (
        Path(s).is_dir() and (Path(s) / "robot.yaml").is_file())


def robot_identity(name_or_path: str | Path) -> str:
    """A robot's identity: its name wherever its file lies.

    A shipped name is itself; a ``robot.yaml`` (or a folder holding one) is its description's
    ``name`` (``load_description``); a URDF is its ``<robot name=...>``; anything else (a name
    recorded by an older checkpoint) is returned as given. Two specifications denote the same
    robot exactly when their identities are equal: ``"romeo"``, ``"robots/romeo/robot.yaml"`` and
    ``"/elsewhere/romeo/robot.yaml"`` (``name: romeo``) are one robot.

    Parameters
    ----------
    name_or_path : str or Path
        A robot specification, as ``load_robot`` takes it.

    Returns
    -------
    str
        The robot's name.
    """
    s = str(name_or_path)
    if s in shipped_robots():
        return s
    if _is_description(s):
        return load_description(s).name
    if s.lower().endswith(".urdf") and Path(s).is_file():
        from torchrc.robot.urdf import read_urdf

        return read_urdf(Path(s)).name
    return s


def robot_spec(name_or_path: str | Path) -> str:
    """The form of a robot specification to record (in a checkpoint or config).

    Parameters
    ----------
    name_or_path : str or Path
        A robot specification, as ``load_robot`` takes it.

    Returns
    -------
    str
        A shipped name as is, an existing file as its absolute path (so it loads from any
        working folder), anything else as given.
    """
    s = str(name_or_path)
    if s in shipped_robots():
        return s
    p = Path(s)
    return str(p.resolve()) if p.exists() else s


def load_robot(name_or_path: str | Path = "asimo", left_tip: str | None = None,
               right_tip: str | None = None, *, joint_names: Sequence[str] | None = None,
               dtype: torch.dtype = torch.float64, device: Device = "cpu",
               exact_origins: bool = False) -> ToolKinematics:  # fmt: skip
    """Load a robot's tool-tip kinematics.

    ``load_robot("asimo")`` / ``"talos"`` / ``"icub"`` / ``"g1"`` load a shipped robot from its
    ``robots/<name>/robot.yaml`` (``torchrc.robot.description``; the real robots need
    ``pip install 'torchrc[robots]'``), ``load_robot("my/robot.yaml")`` any description,
    ``load_robot("path/to.urdf", left_tip=..., right_tip=...)`` any URDF with two wrist links.

    Parameters
    ----------
    name_or_path : str or Path, default "asimo"
        A shipped robot's name, a ``robot.yaml`` (or a folder holding one), or a ``.urdf`` file.
    left_tip, right_tip : str, optional
        The wrist links carrying the tools (required for a URDF; override a description's).
    joint_names : sequence of str, optional
        The active joints, in order (default: the description's, or every movable joint).
    dtype : torch.dtype, default torch.float64
        Floating-point type of the kinematics.
    device : torch.device or str, default "cpu"
        Device of the kinematics.
    exact_origins : bool, default False
        Re-read the URDF origins in float64 (see ``ToolKinematics``).

    Returns
    -------
    ToolKinematics
        The robot, ready for ``tool_tips`` / ``tool_tips_and_jacobian``.

    Raises
    ------
    KeyError
        ``UnknownNameError`` for an unknown robot name or tip link.
    FileNotFoundError
        For a missing file.
    ValueError
        For a malformed URDF or description, or a URDF without ``left_tip``/``right_tip``.
    """
    s = str(name_or_path)
    if _is_description(s):
        desc = load_description(s)
        if left_tip or right_tip:
            desc.tips = (left_tip or desc.tips[0], right_tip or desc.tips[1])
        if joint_names is not None:
            desc.active = list(joint_names)
        desc.exact_origins = desc.exact_origins or exact_origins
        return desc.load(dtype=dtype, device=device)
    path = Path(s)
    if path.suffix.lower() != ".urdf" and not path.exists():
        raise UnknownNameError(f"unknown robot '{s}'; shipped robots are {shipped_robots()} "
                               "(or pass a robot.yaml, or a .urdf with left_tip/right_tip)")
    if left_tip is None or right_tip is None:
        raise ValueError(f"loading {path} needs left_tip= and right_tip= (wrist link names)")
    return ToolKinematics(path, left_tip, right_tip, joint_names=joint_names, dtype=dtype,
                          device=device, exact_origins=exact_origins)
