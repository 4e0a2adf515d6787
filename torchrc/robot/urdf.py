"""Reading a URDF once: the file's bytes, its XML, and pytorch-kinematics' parsed tree.

``read_urdf(path) -> URDFModel`` is the only place that reads or parses a robot file; the
kinematics, the controller and the data cache all use what it returns (the raw bytes identify the
robot in cache keys; the pytorch-kinematics ``Chain`` is the source of the kinematic tree).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

import pytorch_kinematics as pk
import torch

from torchrc.robot.errors import URDFError

__all__ = ["URDFModel", "origin_matrix", "read_urdf"]


@dataclass
class URDFModel:
    """A parsed robot file.

    path : the file; data : its bytes as read; name : ``<robot name=...>``;
    chain : pytorch-kinematics' parsed tree (float32 as parsed; move it with ``.to``);
    mimic : joint -> (master joint, multiplier, offset) for ``<mimic>`` joints
    (q_joint = multiplier · q_master + offset);
    origins : joint -> its ``<origin>`` as a float64 4x4 (pytorch-kinematics 0.10 parses origins
    in float32; ``origin_matrix``).
    """

    path: Path
    data: bytes
    name: str
    chain: pk.Chain
    mimic: dict = field(default_factory=dict)
    origins: dict = field(default_factory=dict)


def origin_matrix(xyz, rpy) -> torch.Tensor:
    """URDF ``<origin xyz rpy>`` -> homogeneous 4x4 (float64): R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    r, p, y = (torch.tensor(float(a), dtype=torch.float64) for a in rpy)
    cr, sr, cp, sp, cy, sy = r.cos(), r.sin(), p.cos(), p.sin(), y.cos(), y.sin()
    T = torch.eye(4, dtype=torch.float64)
    T[:3, :3] = torch.stack([
        torch.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr]),
        torch.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr]),
        torch.stack([-sp, cp * sr, cp * cr])])
    T[:3, 3] = torch.tensor([float(v) for v in xyz], dtype=torch.float64)
    return T


def read_urdf(urdf) -> URDFModel:
    """Read and parse a URDF file (once). ``FileNotFoundError`` for a missing file,
    ``URDFError`` (a ``ValueError``) for anything that is not a usable URDF."""
    path = Path(urdf)
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    data = path.read_bytes()
    try:
        root = ElementTree.fromstring(data)
    except ElementTree.ParseError as exc:
        raise URDFError(f"{path} is not valid XML: {exc}") from exc
    if root.tag != "robot":
        raise URDFError(f"{path} is not a URDF: root element is <{root.tag}>, expected <robot>")
    try:
        chain = pk.build_chain_from_urdf(data)
    except Exception as exc:  # noqa: BLE001 - the parser raises many kinds
        raise URDFError(f"{path} could not be parsed as a URDF: {exc}") from exc
    origins = {}
    for j in root.iter("joint"):
        o = j.find("origin")
        xyz = (o.get("xyz") if o is not None else None) or "0 0 0"
        rpy = (o.get("rpy") if o is not None else None) or "0 0 0"
        try:
            origins[j.get("name")] = origin_matrix(xyz.split(), rpy.split())
        except ValueError as exc:
            raise URDFError(f"{path}: joint '{j.get('name')}' has a malformed <origin>") from exc
    return URDFModel(path, data, root.get("name", path.stem), chain, origins=origins)
