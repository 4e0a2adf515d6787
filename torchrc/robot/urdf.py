"""Reading a URDF once: the file's bytes, its kinematic XML, and pytorch-kinematics' parsed tree.

``read_urdf(path) -> URDFModel`` is the only place that reads or parses a robot file; the
kinematics, the controller and the data cache all use what it returns (the raw bytes identify the
robot in cache keys; the pytorch-kinematics ``Chain`` is the source of the kinematic tree).

Kinematics only: before pytorch-kinematics parses the file, everything but links and joints is
dropped (visuals, collisions, inertials, materials and textures, transmissions, gazebo and other
extension tags), and of a joint only its name, type, origin, parent, child, axis, limit and mimic
are kept. Then, with a clear ``URDFError`` (a ``ValueError``) naming the joint or link:

- duplicate link or joint names, joints naming missing links, unsupported joint types (planar),
  and NaN/inf or malformed numbers in an origin, axis, limit or mimic are refused; so are absurd
  finite ones, which would give NaN/inf tool tips: an origin ``xyz`` or a tool frame beyond
  ``MAX_LENGTH`` m, an ``rpy`` or joint limit beyond ``MAX_VALUE``, a mimic multiplier
  beyond ``MAX_VALUE``, and an ``<axis>`` whose length is not in [1e-6, 1e6] (it cannot be
  normalised reliably: ``0 1e-300 0``);
- a ``floating`` joint at the root (a floating base) is fixed at its origin, with a
  ``KinematicsWarning``; a floating joint elsewhere is refused;
- a ``continuous`` joint becomes revolute with explicit limits [-π, π] (every orientation once),
  with a ``KinematicsWarning``;
- ``<mimic joint=... multiplier=k offset=c>`` joints are followed: q = k·q_master + c (chains of
  mimics are composed); they are not actuated joints of the robot. A ``<mimic>`` on a fixed joint
  is ignored (with a ``KinematicsWarning``) and a fixed joint's ``<axis>`` dropped (a zero axis
  would give NaN frames).

Optionally (``read_urdf(path, locked=..., tools=...)``, what a robot description asks for):

- ``locked`` {joint: value}: each named moving joint becomes a fixed joint at that position
  (origin · M(value), M the joint's rotation or translation); a mimic joint of a locked master is
  locked with it. A locked value outside the joint's limits, a joint not in the file, or a mimic
  joint (lock its master instead) is refused;
- ``tools`` {tip link: (name, 4x4)}: a fixed child link ``name`` of the tip link at that
  transform (the tool frame W).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from torchrc.robot.errors import KinematicsWarning, URDFError

if TYPE_CHECKING:
    from xml.etree import ElementTree

    import pytorch_kinematics as pk

__all__ = ["AXIS_RANGE", "MAX_LENGTH", "MAX_VALUE", "URDFModel", "matrix_rpy", "origin_matrix",
           "read_urdf"]

#: Largest origin / tool-frame translation accepted (m): no robot link is a kilometre long.
MAX_LENGTH = 1e3
#: Largest angle (rad), joint limit (rad or m) or mimic multiplier / offset accepted.
MAX_VALUE = 1e4
#: An axis length outside [1/AXIS_RANGE, AXIS_RANGE] is refused (not reliably normalisable).
AXIS_RANGE = 1e6
_JOINT_CHILDREN = {"origin", "parent", "child", "axis", "limit", "mimic"}
_TYPES = {"revolute", "continuous", "prismatic", "fixed", "floating"}


@dataclass
class URDFModel:
    """A parsed robot file.

    Parameters
    ----------
    path : Path
        The file.
    data : bytes
        Its bytes as read.
    name : str
        ``<robot name=...>``.
    chain : pytorch_kinematics.Chain
        pytorch-kinematics' parsed tree (float32 as parsed; move it with ``.to``).
    mimic : dict
        Joint -> (master joint, multiplier, offset) for ``<mimic>`` joints
        (q_joint = multiplier · q_master + offset).
    origins : dict
        Joint -> its ``<origin>`` as a float64 4x4 (pytorch-kinematics 0.10 parses origins in
        float32; ``origin_matrix``).
    notes : list
        What was adapted (also warned).
    """

    path: Path
    data: bytes
    name: str
    chain: pk.Chain
    mimic: dict = field(default_factory=dict)
    origins: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


def origin_matrix(xyz: Sequence[float], rpy: Sequence[float]) -> torch.Tensor:
    """The homogeneous transform of a URDF ``<origin xyz rpy>``: R = Rz(yaw)·Ry(pitch)·Rx(roll).

    Parameters
    ----------
    xyz : sequence of float
        Translation (m), 3 values.
    rpy : sequence of float
        Roll, pitch, yaw (rad), 3 values.

    Returns
    -------
    Tensor, shape (4, 4)
        float64.
    """
    r, p, y = (torch.tensor(float(a), dtype=torch.float64) for a in rpy)
    cr, sr, cp, sp, cy, sy = r.cos(), r.sin(), p.cos(), p.sin(), y.cos(), y.sin()
    T = torch.eye(4, dtype=torch.float64)
    T[:3, :3] = torch.stack([
        torch.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr]),
        torch.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr]),
        torch.stack([-sp, cp * sr, cp * cr])])
    T[:3, 3] = torch.tensor([float(v) for v in xyz], dtype=torch.float64)
    return T


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        self.notes: list[str] = []

    def fail(self, msg: str):
        raise URDFError(f"{self.path}: {msg}")

    def note(self, msg: str):
        self.notes.append(msg)
        warnings.warn(f"{self.path.name}: {msg}", KinematicsWarning, stacklevel=4)

    def numbers(self, text, what: str, count: int | None = 3, default=None,
                bound: float | None = None) -> list[float]:
        if text is None:
            if default is None:
                self.fail(f"{what} is missing")
            return list(default)
        try:
            vals = [float(v) for v in text.split()]
        except ValueError:
            self.fail(f"{what} is not a number: {text!r}")
        if count is not None and len(vals) != count:
            self.fail(f"{what} must have {count} numbers, got {text!r}")
        if not all(math.isfinite(v) for v in vals):
            self.fail(f"{what} is not finite: {text!r}")
        if bound is not None and any(abs(v) > bound for v in vals):
            self.fail(f"{what} is absurdly large: {text!r} (each |value| must be <= {bound:g})")
        return vals


def _by_name(rd, root, tag: str) -> dict:
    """The ``<tag>`` elements of the robot by name (in order); a missing or duplicate name fails."""
    out = {}
    for el in root.findall(tag):
        name = el.get("name")
        if not name:
            rd.fail(f"a <{tag}> has no name")
        if name in out:
            rd.fail(f"duplicate {tag} name '{name}'")
        out[name] = el
    return out


def _kinematic_xml(root: ElementTree.Element, rd: _Reader):
    """Strip everything but the kinematics, check it, adapt floating/continuous joints.
    -> (mimic dict, origins dict)."""
    from xml.etree import ElementTree  # only when a URDF is read

    for el in list(root):
        if el.tag not in ("link", "joint"):
            root.remove(el)
    links = _by_name(rd, root, "link")
    for link in links.values():
        for el in list(link):
            link.remove(el)
    joints, children = _by_name(rd, root, "joint"), set()
    for name, j in joints.items():
        for el in list(j):
            if el.tag not in _JOINT_CHILDREN:
                j.remove(el)
        for tag in ("parent", "child"):
            el = j.find(tag)
            ln = el.get("link") if el is not None else None
            if ln not in links:
                rd.fail(f"joint '{name}': <{tag} link={ln!r}> is not a link of the file")
        child = j.find("child").get("link")
        if child in children:
            rd.fail(f"link '{child}' is the child of two joints")
        children.add(child)
    roots = [ln for ln in links if ln not in children]
    origins, mimic = {}, {}
    for name, j in joints.items():
        jt = j.get("type")
        if jt not in _TYPES:
            rd.fail(f"joint '{name}' has type {jt!r}; supported are revolute, continuous, "
                    "prismatic, fixed (and floating at the root)")
        o = j.find("origin")
        xyz = rd.numbers(o.get("xyz") if o is not None else None, f"joint '{name}' <origin xyz>",
                         default=(0, 0, 0), bound=MAX_LENGTH)
        rpy = rd.numbers(o.get("rpy") if o is not None else None, f"joint '{name}' <origin rpy>",
                         default=(0, 0, 0), bound=MAX_VALUE)
        origins[name] = origin_matrix(xyz, rpy)
        ax = j.find("axis")
        if ax is not None and jt == "fixed":     # meaningless; a zero axis would give NaN
            j.remove(ax)
        elif ax is not None:
            a = rd.numbers(ax.get("xyz"), f"joint '{name}' <axis xyz>", default=(1, 0, 0))
            if jt in ("revolute", "continuous", "prismatic") and not any(a):
                rd.fail(f"joint '{name}' has a zero <axis xyz>")
            norm = math.hypot(*a)
            if jt in ("revolute", "continuous", "prismatic") and not (
                    1 / AXIS_RANGE <= norm <= AXIS_RANGE):
                rd.fail(f"joint '{name}' <axis xyz={ax.get('xyz')!r}> has length {norm:.3g}, "
                        f"which cannot be normalised reliably (it must lie in "
                        f"[{1 / AXIS_RANGE:g}, {AXIS_RANGE:g}])")
        lim = j.find("limit")
        if lim is not None:
            for key in ("lower", "upper", "velocity", "effort"):
                if lim.get(key) is not None:
                    rd.numbers(lim.get(key), f"joint '{name}' <limit {key}>", count=1,
                               bound=MAX_VALUE if key in ("lower", "upper") else None)
        if jt == "floating":
            if j.find("parent").get("link") not in roots:
                rd.fail(f"joint '{name}' is floating below the root; only a floating base "
                        "(a floating joint at the root) is supported")
            j.set("type", "fixed")
            rd.note(f"floating joint '{name}' fixed at its origin (the base is fixed to the world)")
        elif jt == "continuous":
            j.set("type", "revolute")
            if lim is None:
                lim = ElementTree.SubElement(j, "limit", effort="0", velocity="0")
            lim.set("lower", repr(-math.pi))
            lim.set("upper", repr(math.pi))
            rd.note(f"continuous joint '{name}' given the limits [-pi, pi]")
        m = j.find("mimic")
        if m is not None:
            if jt == "fixed":               # nothing to follow: a fixed joint does not move
                j.remove(m)
                rd.note(f"fixed joint '{name}': its <mimic> ignored (a fixed joint does not move)")
                continue
            k = rd.numbers(m.get("multiplier"), f"joint '{name}' <mimic multiplier>", 1, (1.0,),
                           bound=MAX_VALUE)
            c = rd.numbers(m.get("offset"), f"joint '{name}' <mimic offset>", 1, (0.0,),
                           bound=MAX_VALUE)
            mimic[name] = (m.get("joint"), k[0], c[0])
            j.remove(m)
    for name, (master, _, _) in mimic.items():
        if master not in joints or joints[master].get("type") == "fixed":
            rd.fail(f"joint '{name}' mimics {master!r}, which is not a moving joint of the file")
    resolved = {}
    for name in mimic:                      # compose chains of mimics: q = k·q_master + c
        master, k, c = mimic[name]
        seen = {name}
        while master in mimic:
            if master in seen:
                rd.fail(f"joint '{name}': mimic joints form a cycle through '{master}'")
            seen.add(master)
            m2, k2, c2 = mimic[master]
            master, k, c = m2, k * k2, k * c2 + c
        resolved[name] = (master, k, c)
    return resolved, origins


def _axis_motion(jt: str, axis, value: float) -> torch.Tensor:
    """M(value) of a revolute (Rodrigues) or prismatic joint about/along ``axis`` (float64 4x4)."""
    a = torch.tensor([float(v) for v in axis], dtype=torch.float64)
    a = a / torch.linalg.vector_norm(a)
    M = torch.eye(4, dtype=torch.float64)
    if jt == "prismatic":
        M[:3, 3] = value * a
        return M
    K = torch.tensor([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]],
                     dtype=torch.float64)
    M[:3, :3] += math.sin(value) * K + (1 - math.cos(value)) * (K @ K)
    return M


def matrix_rpy(T: torch.Tensor) -> tuple[list[float], list[float]]:
    """The URDF origin of a homogeneous transform (the inverse of ``origin_matrix``).

    Parameters
    ----------
    T : Tensor, shape (4, 4)
        The transform.

    Returns
    -------
    xyz, rpy : list of float
        Translation (m) and roll, pitch, yaw (rad).
    """
    R = T[:3, :3]
    p = math.atan2(-float(R[2, 0]), math.hypot(float(R[0, 0]), float(R[1, 0])))
    if abs(math.cos(p)) > 1e-9:
        r = math.atan2(float(R[2, 1]), float(R[2, 2]))
        y = math.atan2(float(R[1, 0]), float(R[0, 0]))
    else:                                    # gimbal lock: put everything in yaw
        r, y = 0.0, math.atan2(-float(R[0, 1]), float(R[1, 1]))
    return [float(v) for v in T[:3, 3]], [r, p, y]


def _set_origin(el, T: torch.Tensor) -> None:
    from xml.etree import ElementTree  # only when a URDF is read

    o = el.find("origin")
    if o is None:
        o = ElementTree.SubElement(el, "origin")
    xyz, rpy = matrix_rpy(T)
    o.set("xyz", " ".join(repr(v) for v in xyz))
    o.set("rpy", " ".join(repr(v) for v in rpy))


def _lock(root, rd: _Reader, locked: dict, mimic: dict, origins: dict) -> dict:
    """Fix the ``locked`` joints at their values (and mimics of locked masters) -> mimic left."""
    joints = {j.get("name"): j for j in root.findall("joint")}
    values = {}
    for name, v in locked.items():
        if name not in joints:
            rd.fail(f"locked joint '{name}' is not a joint of the file; joints are "
                    f"{sorted(joints)}")
        if name in mimic:
            rd.fail(f"locked joint '{name}' mimics '{mimic[name][0]}': lock its master instead")
        values[name] = float(v)
    for name, (master, k, c) in mimic.items():
        if master in values:
            values[name] = k * values[master] + c
    for name, v in values.items():
        j = joints[name]
        jt = j.get("type")
        if jt not in ("revolute", "prismatic"):
            rd.fail(f"locked joint '{name}' is {jt}, not a moving joint")
        if not math.isfinite(v) or abs(v) > MAX_VALUE:
            rd.fail(f"locked joint '{name}': position {v} is not finite or absurdly large")
        lim = j.find("limit")
        if lim is not None and name not in mimic:
            lo, hi = float(lim.get("lower", "0")), float(lim.get("upper", "0"))
            if lo < hi and not lo - 1e-12 <= v <= hi + 1e-12:
                rd.fail(f"locked joint '{name}': position {v} is outside its limits "
                        f"[{lo}, {hi}]")
        ax = j.find("axis")
        axis = rd.numbers(ax.get("xyz") if ax is not None else None, "axis", default=(1, 0, 0))
        T = origins[name] @ _axis_motion(jt, axis, v)
        origins[name] = T
        _set_origin(j, T)
        j.set("type", "fixed")
        for tag in ("axis", "limit"):
            if j.find(tag) is not None:
                j.remove(j.find(tag))
    return {n: m for n, m in mimic.items() if n not in values}


def _add_tools(root, rd: _Reader, tools: dict, origins: dict) -> None:
    from xml.etree import ElementTree  # only when a URDF is read

    links = {ln.get("name") for ln in root.findall("link")}
    for tip, (name, T) in tools.items():
        if tip not in links:
            rd.fail(f"tip link '{tip}' is not a link of the file")
        if name in links:
            rd.fail(f"tool frame '{name}' is already a link of the file")
        ElementTree.SubElement(root, "link", name=name)
        j = ElementTree.SubElement(root, "joint", name=f"{name}_joint", type="fixed")
        ElementTree.SubElement(j, "parent", link=tip)
        ElementTree.SubElement(j, "child", link=name)
        T = torch.as_tensor(T, dtype=torch.float64)
        if T.shape != (4, 4) or not torch.isfinite(T).all() \
                or float(T[:3, 3].abs().max()) > MAX_LENGTH:
            rd.fail(f"tool frame of '{tip}': its transform must be a finite 4x4 with a "
                    f"translation of at most {MAX_LENGTH:g} m")
        _set_origin(j, T)
        origins[f"{name}_joint"] = T.clone()
        links.add(name)


def read_urdf(urdf: str | os.PathLike, locked: dict | None = None,
              tools: dict | None = None) -> URDFModel:
    """Read and parse a URDF file (once).

    Parameters
    ----------
    urdf : str or os.PathLike
        The file.
    locked : dict, optional
        Joint name -> the position it is fixed at (module docstring).
    tools : dict, optional
        Tool frames to add (module docstring).

    Returns
    -------
    URDFModel
        The parsed model.

    Raises
    ------
    FileNotFoundError
        A missing file.
    URDFError
        Anything that is not a usable URDF (a ``ValueError``; module docstring).
    """
    from xml.etree import ElementTree  # only when a URDF is read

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
    rd = _Reader(path)
    mimic, origins = _kinematic_xml(root, rd)
    if locked:
        mimic = _lock(root, rd, dict(locked), mimic, origins)
    if tools:
        _add_tools(root, rd, dict(tools), origins)
    if not root.findall("joint"):
        rd.fail("has no joints")
    try:
        import pytorch_kinematics as pk  # imports matplotlib: only when a URDF is read

        chain = pk.build_chain_from_urdf(ElementTree.tostring(root))
    except Exception as exc:  # noqa: BLE001 - the parser raises many kinds
        raise URDFError(f"{path} could not be parsed as a URDF: {exc}") from exc
    return URDFModel(path, data, root.get("name", path.stem), chain, mimic=mimic,
                     origins=origins, notes=rd.notes)
