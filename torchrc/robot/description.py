"""Robot descriptions: one ``robot.yaml`` per robot -> a ready ``ToolKinematics``.

``load_description("talos")`` reads ``robots/talos/robot.yaml`` (a shipped robot), or any
``path/to/robot.yaml``; ``description.load()`` builds the kinematics. The file (see
``robots/README.md`` for a worked example)::

    name: talos
    urdf: {package: example-robot-data, path: talos_data/robots/talos_reduced.urdf}
                               # path: the file inside the installed distribution, given by its
                               # last folders and name (relative, no '..'), matching one file
                               # or a path relative to the yaml file: urdf: asimo.urdf
    tips: {left: arm_left_7_link, right: arm_right_7_link}
    tool_frame:                # tip link -> W (x out of the hand), per hand; optional
      left:  {rpy: [r, p, y], xyz: [x, y, z]}
      right: {rpy: [r, p, y]}
    active: [torso_1_joint, ...]   # the network's outputs, in order
    locked: {leg_left_4_joint: 0.3}   # every other joint is locked: here or at 0 (clamped)
    default_posture: {...}     # the controller's null-space posture (active joints, inside
                               # their limits; others 0 clamped)
    weights: {...}             # the controller's joint weights (default 1; > 0): the cost of
                               # moving a joint, so a heavier joint moves less
    velocity_limits: {...}     # |q̇| max, replacing the URDF's (optional)
    exact_origins: true        # joint origins in float64 (default false)
    controller: {substeps: 20} # ControllerSettings fields for this robot (optional)
    workspace:
      left_center: [x, y, z]   # centre of the left hand's pattern (world frame, m)
      right_center: [x, y, z]  # the target plane is x = centre x
      arm_length: 0.55         # the paper's radii/offsets scale by arm_length / 0.43
                               # (or scale: 1.0)

Every problem is one ``KinematicsError`` naming the file and what is wrong.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from importlib import metadata, resources
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from torchrc.errors import KinematicsError, MissingPackageError, UnknownNameError
from torchrc.robot.urdf import MAX_LENGTH, MAX_VALUE, origin_matrix, read_urdf

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics
    from torchrc.types import Device

__all__ = ["PAPER_ARM_LENGTH", "Description", "MissingPackageError", "Workspace", "check_values",
           "load_description", "shipped_robots"]

#: The arm length (shoulder to wrist point, m) the paper's 10 cm circles and 5 cm offsets are for
PAPER_ARM_LENGTH = 0.43
_KEYS = {"name", "urdf", "tips", "tool_frame", "active", "locked", "default_posture", "weights",
         "velocity_limits", "exact_origins", "workspace", "controller", "notes"}


@dataclass(frozen=True)
class Workspace:
    """Where the paper's pattern lies for one robot: circle centres per hand (world frame, m)
    and the scale of the paper's radii and offsets (1 for the ASIMO-like robot)."""

    left_center: tuple = (0.30, 0.25, 0.75)
    right_center: tuple = (0.30, -0.25, 0.75)
    scale: float = 1.0


@dataclass
class Description:
    """A parsed ``robot.yaml`` (see the module docstring); ``load()`` -> ``ToolKinematics``."""

    name: str
    source: Path
    urdf: Path
    tips: tuple
    active: list
    locked: dict = field(default_factory=dict)
    tools: tuple | None = None
    default_posture: dict = field(default_factory=dict)
    weights: dict = field(default_factory=dict)
    velocity_limits: dict = field(default_factory=dict)
    exact_origins: bool = False
    workspace: Workspace = field(default_factory=Workspace)
    controller: dict = field(default_factory=dict)

    def load(self, dtype: torch.dtype = torch.float64, device: Device = "cpu") -> ToolKinematics:
        """Build the robot this description describes.

        Parameters
        ----------
        dtype : torch.dtype, default torch.float64
            The kinematics' dtype.
        device : torch.device or str, default "cpu"
            Its device.

        Returns
        -------
        ToolKinematics
            With the description's active joints, locked joints, tool frames and velocity
            limits; its ``controller_defaults``, ``workspace`` and ``description`` set.

        Raises
        ------
        UnknownNameError
            ``default_posture`` or ``weights`` name a joint that is not active.
        KinematicsError
            A default posture outside the limits or a weight <= 0.
        """
        from torchrc.robot.kinematics import ToolKinematics

        robot = ToolKinematics(self.urdf, *self.tips, joint_names=self.active, dtype=dtype,
                               device=device, name=self.name, exact_origins=self.exact_origins,
                               locked=self.locked or None, tools=self.tools,
                               velocity_limits=self.velocity_limits or None)
        for what, d in (("default_posture", self.default_posture), ("weights", self.weights)):
            bad = sorted(set(d) - set(robot.joint_names))
            if bad:
                raise UnknownNameError(f"{self.source}: {what} names {bad}, which are not active "
                                       f"joints; active joints are {robot.joint_names}")
        _check_posture(self.source, self.default_posture, robot)
        bad = sorted(k for k, v in self.weights.items() if not v > 0)
        if bad:
            raise KinematicsError(f"{self.source}: weights of {bad} must be > 0")
        robot.controller_defaults = {"default_posture": dict(self.default_posture),
                                     "weights": dict(self.weights),
                                     "settings": dict(self.controller)}
        robot.workspace = self.workspace
        robot.description = self
        return robot


def shipped_robots() -> list[str]:
    """Names of the robots shipped in ``torchrc.robots`` (folders with a ``robot.yaml``)."""
    root = resources.files("torchrc.robots")
    return sorted(p.name for p in root.iterdir() if p.joinpath("robot.yaml").is_file())


def _check_posture(src, posture: dict, robot) -> None:
    """``default_posture`` values inside the joints' limits (they are not clamped silently)."""
    names = robot.joint_names
    bad = []
    for k, v in posture.items():
        lo, hi = float(robot.lower[names.index(k)]), float(robot.upper[names.index(k)])
        if not lo - 1e-9 <= v <= hi + 1e-9:
            bad.append(f"{k} = {v} (limits {lo:.4g} … {hi:.4g})")
    if bad:
        raise KinematicsError(f"{src}: default_posture outside the joint limits: {', '.join(bad)}")


def _package_file(src: Path, package, rel) -> Path:
    """``urdf: {package, path}``: the one file of the installed distribution ``package`` whose
    path ends with the path components of ``path`` (e.g. ``talos_data/robots/talos.urdf``)."""
    if not isinstance(package, str) or not package.strip():
        raise KinematicsError(f"{src}: urdf.package must be a distribution name, got {package!r}")
    if not isinstance(rel, str) or not rel.strip():
        raise KinematicsError(f"{src}: urdf.path must be a file path, got {rel!r}")
    parts = rel.replace("\\", "/").split("/")
    if rel.startswith(("/", "~")) or ":" in parts[0] or any(p in ("", ".", "..") for p in parts):
        raise KinematicsError(
            f"{src}: urdf.path {rel!r} must be relative, without '.', '..' or empty parts: the "
            f"file's last folders and name inside the installed package '{package}' (e.g. "
            "talos_data/robots/talos_reduced.urdf); for a file of your own give urdf: <path "
            "relative to the yaml>")
    try:
        dist = metadata.distribution(package)
    except metadata.PackageNotFoundError:
        raise MissingPackageError(
            f"{src}: the URDF comes from the package '{package}', which is not installed "
            f"(pip install '{package}', or pip install 'torchrc[robots]')") from None
    found = [f for f in dist.files or ()
             if str(f).replace("\\", "/").split("/")[-len(parts):] == parts]
    if len(found) > 1:
        raise KinematicsError(f"{src}: urdf.path {rel!r} matches {len(found)} files of package "
                              f"'{package}' ({', '.join(str(f) for f in found[:4])}); give more "
                              "of its folders")
    if not found:
        near = [str(f) for f in dist.files or () if str(f).endswith("/" + parts[-1])][:4]
        raise KinematicsError(f"{src}: package '{package}' has no file '{rel}'"
                              + (f"; files of that name: {near}" if near else ""))
    return Path(str(dist.locate_file(found[0])))


def _vec(src, what, v, n=3) -> list[float]:
    try:
        vals = [float(x) for x in v]
    except (TypeError, ValueError):
        raise KinematicsError(f"{src}: {what} must be {n} numbers, got {v!r}") from None
    if len(vals) != n or not all(math.isfinite(x) for x in vals):
        raise KinematicsError(f"{src}: {what} must be {n} finite numbers, got {v!r}")
    return vals


def _numbers(src, what, d) -> dict:
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise KinematicsError(f"{src}: {what} must be a mapping joint -> number, got {d!r}")
    out = {}
    for k, v in d.items():
        try:
            out[str(k)] = float(v)
        except (TypeError, ValueError):
            raise KinematicsError(f"{src}: {what}: '{k}' must be a number, got {v!r}") from None
        if not math.isfinite(out[str(k)]):
            raise KinematicsError(f"{src}: {what}: '{k}' is not finite")
    return out


def _resolve(name_or_path) -> Path:
    s = str(name_or_path)
    if s in shipped_robots():
        return Path(str(resources.files("torchrc.robots").joinpath(s, "robot.yaml")))
    p = Path(s)
    if p.is_dir():
        p = p / "robot.yaml"
    if p.suffix.lower() not in (".yaml", ".yml") or not p.is_file():
        raise UnknownNameError(f"unknown robot '{s}'; shipped robots are {shipped_robots()} "
                               "(or pass a robot.yaml, or a .urdf with left_tip/right_tip)")
    return p


def load_description(name_or_path: str | os.PathLike) -> Description:
    """Read a shipped robot's (by name) or any ``robot.yaml`` (module docstring).

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A shipped robot's name, a robot.yaml, or a folder holding one.

    Returns
    -------
    Description
        The checked description.

    Raises
    ------
    KinematicsError
        Invalid YAML, unknown or missing keys, or bad values (the message names the file and
        the entry).
    """
    import yaml

    src = _resolve(name_or_path)
    try:
        raw = yaml.safe_load(src.read_text())
    except yaml.YAMLError as exc:
        raise KinematicsError(f"{src}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise KinematicsError(f"{src}: expected a mapping at the top level")
    unknown = sorted(set(raw) - _KEYS)
    if unknown:
        raise KinematicsError(f"{src}: unknown keys {unknown}; known are {sorted(_KEYS)}")
    check_values(src, raw)
    for key in ("urdf", "tips", "active", "workspace"):
        if key not in raw:
            raise KinematicsError(f"{src}: '{key}' is missing")
    u = raw["urdf"]
    if isinstance(u, dict):
        if set(u) != {"package", "path"}:
            raise KinematicsError(f"{src}: urdf must be a path or {{package: ..., path: ...}}, "
                                  f"got the keys {sorted(u)}")
        urdf = _package_file(src, u["package"], u["path"])
    elif isinstance(u, str) and u.strip():
        urdf = (src.parent / u).resolve()
        if not urdf.is_file():
            raise KinematicsError(f"{src}: urdf {u!r} is not a file (a path relative to the "
                                  f"yaml's folder: {urdf})")
    else:
        raise KinematicsError(f"{src}: urdf must be a path or {{package: ..., path: ...}}, "
                              f"got {u!r}")
    tips = raw["tips"]
    if not isinstance(tips, dict) or set(tips) != {"left", "right"}:
        raise KinematicsError(f"{src}: tips must be {{left: <link>, right: <link>}}")
    tips = (str(tips["left"]), str(tips["right"]))
    tools = None
    if raw.get("tool_frame") is not None:
        tf = raw["tool_frame"]
        if not isinstance(tf, dict) or set(tf) != {"left", "right"}:
            raise KinematicsError(f"{src}: tool_frame must have a left and a right entry")
        mats = []
        for side in ("left", "right"):
            e = tf[side] or {}
            mats.append(origin_matrix(_vec(src, f"tool_frame.{side}.xyz", e.get("xyz", (0, 0, 0))),
                                      _vec(src, f"tool_frame.{side}.rpy", e.get("rpy", (0, 0, 0)))))
        tools = tuple(mats)
    active = raw["active"]
    if not isinstance(active, list) or not active or len(set(active)) != len(active):
        raise KinematicsError(f"{src}: active must be a non-empty list of distinct joint names")
    active = [str(a) for a in active]
    ws = raw["workspace"] or {}
    if "scale" in ws and "arm_length" in ws:
        raise KinematicsError(f"{src}: workspace: give scale or arm_length, not both")
    scale = float(ws["scale"]) if "scale" in ws else (
        float(ws["arm_length"]) / PAPER_ARM_LENGTH if "arm_length" in ws else 1.0)
    if not (math.isfinite(scale) and scale > 0):
        raise KinematicsError(f"{src}: workspace scale must be finite and > 0, got {scale}")
    for k in ("left_center", "right_center"):
        if k not in ws:
            raise KinematicsError(f"{src}: workspace.{k} is missing")
    lc, rc = (tuple(_vec(src, f"workspace.{k}", ws[k])) for k in ("left_center", "right_center"))
    if lc[0] != rc[0]:
        raise KinematicsError(f"{src}: workspace centres must lie in one plane x = const, got "
                              f"x = {lc[0]} and {rc[0]}")
    locked = _numbers(src, "locked", raw.get("locked"))
    bad = sorted(set(locked) & set(active))
    if bad:
        raise KinematicsError(f"{src}: joints {bad} are both active and locked")
    d = Description(name=str(raw.get("name", src.parent.name)), source=src, urdf=urdf, tips=tips,
                    active=active, tools=tools,
                    default_posture=_numbers(src, "default_posture", raw.get("default_posture")),
                    weights=_numbers(src, "weights", raw.get("weights")),
                    velocity_limits=_numbers(src, "velocity_limits", raw.get("velocity_limits")),
                    exact_origins=bool(raw.get("exact_origins", False)),
                    workspace=Workspace(lc, rc, scale),
                    controller=dict(raw.get("controller") or {}))
    d.locked = _lock_rest(d, locked)
    return d


_WORKSPACE_KEYS = {"left_center", "right_center", "scale", "arm_length"}


def check_values(src: str | os.PathLike, raw: dict) -> None:
    """Types and magnitudes of a parsed ``robot.yaml`` (``raw``: its top-level mapping), before
    anything is built from it: one ``KinematicsError`` naming the file and the
    entry. Strings where text is meant, mappings where mappings are, booleans as YAML booleans
    (``exact_origins: 'false'`` is refused, not read as True), numbers as numbers (not strings or
    booleans) and no absurd magnitudes (a string that reads as a number counts: YAML 1.1 reads ``1e-3`` as one), (lengths up to ``MAX_LENGTH`` m, angles and joint values up
    to ``MAX_VALUE``), and only the known keys inside ``workspace``.

    Parameters
    ----------
    src : str or os.PathLike
        The file (named in the error).
    raw : dict
        Its parsed top-level mapping.

    Raises
    ------
    KinematicsError
        The first bad entry.
    """
    def fail(msg):
        raise KinematicsError(f"{src}: {msg}")

    def number(what, v, bound, positive=False) -> None:
        if isinstance(v, str):       # YAML 1.1 reads 1e-3 (no dot) as a string
            try:
                v = float(v)
            except ValueError:
                v = None
            if v is None:
                fail(f"{what} must be a number, got a string that is not one")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            fail(f"{what} must be a number, got {v!r} ({type(v).__name__})")
        if not math.isfinite(v) or abs(v) > bound or (positive and v <= 0):
            fail(f"{what} must be a finite number{' > 0' if positive else ''} of magnitude at "
                 f"most {bound:g}, got {v!r}")

    def vector(what, v, bound) -> None:
        if not isinstance(v, (list, tuple)) or len(v) != 3:
            fail(f"{what} must be a list of 3 numbers, got {v!r}")
        for i, x in enumerate(v):
            number(f"{what}[{i}]", x, bound)

    def mapping(what, v) -> dict:
        if v is None:
            return {}
        if not isinstance(v, dict):
            fail(f"{what} must be a mapping, got {v!r} ({type(v).__name__})")
        return v

    if "name" in raw and not isinstance(raw["name"], str):
        fail(f"name must be a string, got {raw['name']!r}")
    u = raw.get("urdf")
    if isinstance(u, dict):
        if not all(isinstance(u.get(k), str) for k in ("package", "path")):
            fail("urdf must be a path or {package: <name>, path: <file in it>} (strings)")
    elif u is not None and not isinstance(u, str):
        fail(f"urdf must be a path (a string), got {u!r}")
    tips = mapping("tips", raw.get("tips"))
    if not all(isinstance(v, str) for v in tips.values()):
        fail(f"tips must map left/right to link names (strings), got {tips!r}")
    active = raw.get("active")
    if isinstance(active, list) and not all(isinstance(a, str) for a in active):
        fail(f"active must be a list of joint names (strings), got {active!r}")
    tf = mapping("tool_frame", raw.get("tool_frame"))
    for side, e in tf.items():
        e = mapping(f"tool_frame.{side}", e)
        bad = sorted(set(e) - {"xyz", "rpy"})
        if bad:
            fail(f"tool_frame.{side}: unknown keys {bad}; known are ['rpy', 'xyz']")
        if "xyz" in e:
            vector(f"tool_frame.{side}.xyz", e["xyz"], MAX_LENGTH)
        if "rpy" in e:
            vector(f"tool_frame.{side}.rpy", e["rpy"], MAX_VALUE)
    for key in ("locked", "default_posture", "weights", "velocity_limits"):
        for joint, v in mapping(key, raw.get(key)).items():
            number(f"{key}.{joint}", v, MAX_VALUE)
    if "exact_origins" in raw and not isinstance(raw["exact_origins"], bool):
        fail(f"exact_origins must be true or false (a YAML boolean), got "
             f"{raw['exact_origins']!r} ({type(raw['exact_origins']).__name__})")
    mapping("controller", raw.get("controller"))
    ws = mapping("workspace", raw.get("workspace"))
    unknown = sorted(set(ws) - _WORKSPACE_KEYS)
    if unknown:
        fail(f"workspace: unknown keys {unknown}; known are {sorted(_WORKSPACE_KEYS)}")
    for k in ("left_center", "right_center"):
        if k in ws:
            vector(f"workspace.{k}", ws[k], MAX_LENGTH)
    for k in ("scale", "arm_length"):
        if k in ws:
            number(f"workspace.{k}", ws[k], MAX_LENGTH, positive=True)


def _lock_rest(d: Description, locked: dict) -> dict:
    """The locked posture: every moving joint that is neither active nor a mimic: its value in
    ``locked``, else 0 clamped into its limits. Unknown active joints are named here."""
    model = read_urdf(d.urdf)
    names = model.chain.get_joint_parameter_names()
    lo, hi = model.chain.get_joint_limits()
    missing = [a for a in d.active if a not in names]
    if missing:
        raise UnknownNameError(f"{d.source}: active joints {missing} are not moving joints of "
                               f"{d.urdf.name}; its joints are {names}")
    out = {}
    for n, a, b in zip(names, lo, hi):
        if n in d.active or n in model.mimic:
            continue
        a, b = float(a), float(b)
        if n in locked and not a - 1e-9 <= locked[n] <= b + 1e-9:
            raise KinematicsError(f"{d.source}: locked: {n} = {locked[n]} is outside its limits "
                                  f"{a:.4g} … {b:.4g}")
        out[n] = locked[n] if n in locked else min(max(0.0, a), b)
    mimics = sorted(set(locked) & set(model.mimic))
    if mimics:
        raise KinematicsError(f"{d.source}: locked: {', '.join(mimics)} "
                              f"{'is a mimic joint' if len(mimics) == 1 else 'are mimic joints'}"
                              f" (following {', '.join(model.mimic[m][0] for m in mimics)}): it "
                              "moves with its master; lock the master instead (its mimics are "
                              "locked with it)")
    extra = sorted(set(locked) - set(out))
    if extra:
        raise UnknownNameError(f"{d.source}: locked joints {extra} are not moving joints of "
                               f"{d.urdf.name}; its joints are {names}")
    return out
