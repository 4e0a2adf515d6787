"""The robot wizard: ``torchrc robot init`` writes a ``robot.yaml`` for any URDF, ``torchrc robot
check`` verifies one.

``init(urdf, left_tip, right_tip, out)`` proposes every field of a robot description
(``torchrc.robot.description``) from the URDF alone and confirms it with the controller:

1. **active joints**: the moving (non-mimic) joints on the paths from the root to the two tip
   links: the torso (shared by both paths) and the arms; every other joint is locked at 0
   (clamped into its limits);
2. **tool frames** W, per hand, at q = 0 (clamped): x = (wrist − elbow)/|wrist − elbow| (out of
   the hand), y = the world's +y orthogonalised against x, z = x × y; written as the rpy of
   R_tip,W = R_world,tipᵀ · [x y z] (omitted when it is the identity). The shoulder is the first
   joint of an arm below the torso, the elbow the first joint above the tip that lies more than
   a quarter of the shoulder–tip distance from the tip;
3. **scale** = arm length / 0.43 m, the arm length |shoulder − elbow| + |elbow − wrist| (mean of
   both arms);
4. **workspace**: candidates around the rule centre = shoulder + scale · (0.30, ±0.08, −0.25) m
   (where the paper robot's centres lie relative to its shoulders; x forward, y left, z up as in
   REP 103). From there a pattern search moves the centres in steps of 3 cm · scale
   forward/back and up/down (both hands alike) to the best of the 8 neighbours, as long as that
   lowers the quick check's residual, at most 4 steps from the rule; at a local minimum the step
   is halved, twice (1.5 and 0.75 cm · scale), and the last minimum is still tried by the training
   set even above the quick check's tolerance. A candidate passes when the controller solves 16 points of the placed training pattern, its
   radii and offsets enlarged by 15 % (a margin: tracking needs more than static reach), for
   every training offset within 0.5 mm, and is then confirmed by generating the training set
   itself (``torchrc.data.training_set``: residual ≤ 1 mm on every sample);
5. **default posture**: ``WholeBodyController(robot).solve(centres, default offset)`` from q = 0
   (clamped), the default offset being ``placement(robot).default_offset`` (the paper's
   (0.05, 0, 0) m · scale): the posture the controller's null space pulls to;
6. **weights** 4 on the torso joints (they move both hands; a weight is the cost of moving a joint,
   so the arms do most of the work), 1 elsewhere; ``controller: {substeps: 20}``.

The URDF is referenced as ``{package, path}`` when it belongs to an installed distribution (e.g.
example-robot-data), else by a path relative to the yaml.

``check(path)`` prints the FK of the description against pinocchio (when installed), the
controller's residual on the training pattern per training offset and hand, and which joint
limits bind; an unreachable workspace is an error naming hand, offset and binding limits.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import warnings
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING
from xml.etree import ElementTree

import torch

from torchrc.errors import KinematicsError, UnknownNameError

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["check", "fk_vs_pinocchio", "init", "main", "propose"]

#: rule centre relative to the shoulder, for the paper's 0.43 m arm (m; left hand, y mirrored)
RULE = (0.30, 0.08, -0.25)
#: the search step (paper metres, times the scale) and how far the search may move (steps)
STEP = 0.03
MAX_STEPS = 4
#: a candidate passes the quick check when every sampled pattern point is solved within this (m)
QUICK_TOL = 5e-4
#: the quick check asks for this much more than the pattern (circle radii and offsets x 1.15):
#: tracking the real pattern needs a margin beyond static reach
MARGIN = 1.15
TORSO_WEIGHT = 4.0


# ----------------------------------------------------------------------------- the URDF's tree
def _tree(data: bytes) -> dict:
    """child link -> (joint name, joint type, parent link)."""
    root = ElementTree.fromstring(data)
    return {j.find("child").get("link"): (j.get("name"), j.get("type"), j.find("parent").get("link"))
            for j in root.iter("joint") if j.find("child") is not None}


def _path_joints(tree: dict, tip: str, moving: set) -> list[str]:
    """The moving joints from the root down to ``tip``, in order."""
    out, link, seen = [], tip, set()
    while link in tree and link not in seen:
        seen.add(link)
        name, _, parent = tree[link]
        if name in moving:
            out.append(name)
        link = parent
    return out[::-1]


def _child_of(tree: dict) -> dict:
    return {v[0]: k for k, v in tree.items()}


def _positions(chain, names, lo, hi):
    """Link name -> world 4x4 at q = 0 clamped into the limits (float64)."""
    th = torch.clamp(torch.zeros(len(names)), lo, hi)
    fk = chain.forward_kinematics(th[None].to(chain.dtype))
    return {k: v.get_matrix()[0].to(torch.float64) for k, v in fk.items()}


def _package_ref(urdf: Path):
    """``{package, path}`` when ``urdf`` is a file of an installed distribution, else None."""
    urdf = urdf.resolve()
    for dist in metadata.distributions():
        try:
            base = Path(str(dist.locate_file(""))).resolve()
        except (OSError, ValueError):
            continue
        if base not in urdf.parents:
            continue
        files = [str(f).replace("\\", "/") for f in dist.files or ()]
        rel = urdf.relative_to(base).as_posix()
        if rel not in files:
            continue
        parts = rel.split("/")
        for k in range(min(3, len(parts)), len(parts) + 1):   # the shortest unique tail
            tail = parts[-k:]
            if sum(f.split("/")[-k:] == tail for f in files) == 1:
                return {"package": dist.metadata["Name"], "path": "/".join(tail)}
    return None


# ----------------------------------------------------------------------------- the proposal
def propose(urdf: str | os.PathLike, left_tip: str, right_tip: str, *, name: str | None = None,
            active: list[str] | None = None) -> dict:
    """The description the URDF suggests before the controller is asked (module docstring,
    steps 1–3 and the rule workspace).

    Parameters
    ----------
    urdf : str or os.PathLike
        The URDF file.
    left_tip, right_tip : str
        The links that hold the tools.
    name : str, optional
        The robot's name (default: the URDF's).
    active : list of str, optional
        The joints to keep active (default: the moving joints on the paths from the root to
        the two tip links; module docstring, step 1).

    Returns
    -------
    dict
        The description in ``robot.yaml`` form, plus ``"_shoulders"`` (the two shoulder points)
        for the workspace search.

    Raises
    ------
    FileNotFoundError
        No such URDF.
    """
    from torchrc.robot.urdf import matrix_rpy, read_urdf

    urdf = Path(urdf)
    if not urdf.is_file():
        raise FileNotFoundError(f"URDF not found: {urdf}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = read_urdf(urdf)
    chain = model.chain
    names = chain.get_joint_parameter_names()
    lo, hi = (torch.as_tensor(t, dtype=torch.float32) for t in chain.get_joint_limits())
    tree = _tree(model.data)
    links = set(chain.get_link_names())
    for side, tip in (("left", left_tip), ("right", right_tip)):
        if tip not in links:
            raise UnknownNameError(f"{urdf.name}: the {side} tip link '{tip}' is not a link; "
                                   f"links are {sorted(links)}")
    moving = set(names) - set(model.mimic)
    paths = [_path_joints(tree, t, moving) for t in (left_tip, right_tip)]
    n_common = 0
    while (n_common < min(map(len, paths)) and paths[0][n_common] == paths[1][n_common]):
        n_common += 1
    torso, arms = paths[0][:n_common], [p[n_common:] for p in paths]
    for side, arm in zip(("left", "right"), arms):
        if len(arm) < 3:
            raise KinematicsError(f"{urdf.name}: only {len(arm)} joints move the {side} tip "
                                  f"alone ({arm}); is the tip link a wrist?")
    child = _child_of(tree)
    T = _positions(chain, names, lo, hi)
    tools, shoulders, lengths = {}, [], []
    for side, tip, arm in zip(("left", "right"), (left_tip, right_tip), arms):
        wrist = T[tip][:3, 3]
        pts = [T[child[j]][:3, 3] for j in arm]
        shoulder = pts[0]
        reach = float((wrist - shoulder).norm())
        elbow = next((p for p in reversed(pts) if float((p - wrist).norm()) > 0.25 * reach),
                     shoulder)
        lengths.append(float((shoulder - elbow).norm() + (elbow - wrist).norm()))
        shoulders.append(shoulder)
        x = (wrist - elbow) / (wrist - elbow).norm()
        y = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
        y = y - (y @ x) * x
        if float(y.norm()) < 1e-6:
            raise KinematicsError(f"{urdf.name}: the {side} forearm points along y at q = 0; "
                                  "give tool_frame by hand")
        y = y / y.norm()
        M = torch.eye(4, dtype=torch.float64)
        M[:3, :3] = T[tip][:3, :3].T @ torch.stack([x, y, torch.linalg.cross(x, y)], 1)
        if not torch.allclose(M, torch.eye(4, dtype=torch.float64), atol=1e-6):
            tools[side] = {"rpy": [round(v, 6) for v in matrix_rpy(M)[1]]}
    arm_length = sum(lengths) / 2
    scale = arm_length / 0.43
    centres = _rule_centres(shoulders, scale)
    if active is None:
        active = torso + arms[0] + arms[1]
    desc = {
        "name": name or model.name,
        "urdf": _package_ref(urdf) or str(urdf.resolve()),
        "tips": {"left": left_tip, "right": right_tip},
        **({"tool_frame": {s: tools.get(s, {}) for s in ("left", "right")}} if tools else {}),
        "active": list(active),
        "locked": {},
        "weights": {j: TORSO_WEIGHT for j in torso if j in active},
        "controller": {"substeps": 20},
        "workspace": {"left_center": centres[0], "right_center": centres[1],
                      "arm_length": round(arm_length, 4)},
        "_shoulders": [s.tolist() for s in shoulders],
    }
    return desc


def _rule_centres(shoulders, scale, dx: float = 0.0, dz: float = 0.0):
    sx = float(sum(s[0] for s in shoulders)) / 2
    sz = float(sum(s[2] for s in shoulders)) / 2
    x = sx + scale * (RULE[0] + dx)
    z = sz + scale * (RULE[2] + dz)
    return ([round(x, 4), round(float(shoulders[0][1]) + scale * RULE[1], 4), round(z, 4)],
            [round(x, 4), round(float(shoulders[1][1]) - scale * RULE[1], 4), round(z, 4)])


# ----------------------------------------------------------------------------- writing
def _yaml(desc: dict, out_dir: Path) -> str:
    """The robot.yaml text (with a comment per field)."""
    import yaml

    d = {k: v for k, v in desc.items() if not k.startswith("_")}
    if isinstance(d["urdf"], str):
        d["urdf"] = os.path.relpath(d["urdf"], out_dir)

    notes = {
        "urdf": "# a path relative to this file, or {package, path} in an installed distribution",
        "tips": "# the wrist links",
        "tool_frame": "# tip link -> W: x out of the hand (elbow -> wrist at q = 0), y left",
        "active": "# torso + arms (the joints that move the tips); the network's outputs",
        "locked": "# every other moving joint is locked here or at 0 (clamped into its limits)",
        "default_posture": "# solved at the circle centres with the scaled default offset",
        "weights": "# cost of moving a joint (default 1): the torso moves less than the arms",
        "controller": "# ControllerSettings fields for this robot",
        "workspace": "# placed by a search; the controller reaches the training pattern",
    }
    lines = ["# written by 'torchrc robot init'; check it with 'torchrc robot check <this file>'"]
    text = yaml.safe_dump(d, default_flow_style=None, sort_keys=False, width=100)
    for line in text.splitlines():
        key = line.split(":", 1)[0]
        if not line.startswith(" ") and key in notes:
            lines.append(notes[key])
        lines.append(line)
    return "\n".join(lines) + "\n"


def _write(path: Path, desc: dict) -> None:
    from torchrc.paper.outputs import atomic_write_text

    atomic_write_text(path, _yaml(desc, path.parent))


def _load(path: Path):
    from torchrc.robot.load import load_robot

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_robot(str(path))


def _quick_residual(robot) -> float:
    """The controller's worst residual (m) on 16 points of the placed pattern x every training
    offset, both enlarged by ``MARGIN``, solved from the posture at the centres."""
    from torchrc.data import placement
    from torchrc.robot.control import WholeBodyController

    ws = placement(robot)
    ctrl = WholeBodyController(robot)
    centres = torch.tensor([ws.left_center, ws.right_center], dtype=robot.dtype)
    q_c = ctrl.solve(centres, torch.tensor(ws.default_offset, dtype=robot.dtype).expand(2, 3))
    pat = ws.training_pattern()[::16].to(robot.dtype)                      # (16, 2, 3)
    pat = centres + MARGIN * (pat - centres)
    offs = MARGIN * torch.stack([torch.as_tensor(v, dtype=robot.dtype)
                                 for v in ws.train_offsets.values()])
    K, P = offs.shape[0], pat.shape[0]
    _, res = ctrl.solve(pat.expand(K, P, 2, 3), offs[:, None].expand(K, P, 2, 3), q_c,
                        max_iter=200, return_residual=True)
    return float(res.max())


def _default_posture(robot) -> dict:
    """Module docstring, step 5: rounded inwards so that it stays inside the limits."""
    from torchrc.data import placement
    from torchrc.robot.control import WholeBodyController

    ws = placement(robot)
    ctrl = WholeBodyController(robot, default_posture={})
    centres = torch.tensor([ws.left_center, ws.right_center], dtype=robot.dtype)
    q0 = robot.clamp(torch.zeros(robot.dof, dtype=robot.dtype))
    q = ctrl.solve(centres, torch.tensor(ws.default_offset, dtype=robot.dtype).expand(2, 3), q0)
    out = {}
    for n, v, a, b in zip(robot.joint_names, q.tolist(), robot.lower.tolist(),
                          robot.upper.tolist()):
        out[n] = min(max(round(v, 4), math.ceil(a * 1e4) / 1e4), math.floor(b * 1e4) / 1e4)
    return out


def init(urdf: str | os.PathLike, left_tip: str, right_tip: str,
         out: str | os.PathLike | None = None, *, name: str | None = None,
         active: list[str] | None = None, echo: Callable[[str], object] = print) -> Path:
    """Write ``<out>/robot.yaml`` for ``urdf`` (module docstring).

    Parameters
    ----------
    urdf : str or os.PathLike
        The URDF file.
    left_tip, right_tip : str
        The links that hold the tools.
    out : str or os.PathLike, optional
        The folder (default: one named after the robot in the working folder).
    name : str, optional
        The robot's name.
    active : list of str, optional
        The joints to keep active (as ``propose``).
    echo : callable, default print
        Progress lines.

    Returns
    -------
    Path
        The robot.yaml written.

    Raises
    ------
    FileExistsError
        A robot.yaml exists there (it is never replaced).
    KinematicsError
        No candidate workspace passes (the message names the closest candidate's unreachable
        (hand, offset) pairs and binding limits).
    """
    from torchrc.data import training_set

    desc = propose(urdf, left_tip, right_tip, name=name, active=active)
    out = Path(out) if out is not None else Path(desc["name"])
    path = out / "robot.yaml"
    if path.exists():
        raise FileExistsError(f"{path} exists; choose another --out or remove it")
    out.mkdir(parents=True, exist_ok=True)
    echo(f"{desc['name']}: {len(desc['active'])} active joints {desc['active']}")
    echo(f"  arm length {desc['workspace']['arm_length']} m (scale "
         f"{desc['workspace']['arm_length'] / 0.43:.3f}); tool frames "
         f"{desc.get('tool_frame', 'identity')}")
    shoulders = [torch.tensor(s, dtype=torch.float64) for s in desc["_shoulders"]]
    scale = desc["workspace"]["arm_length"] / 0.43
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".robot.", suffix=".yaml")
    os.close(fd)
    tmp = Path(tmp)
    tried: dict = {}

    def quick(step):
        if step not in tried:
            lc, rc = _rule_centres(shoulders, scale, STEP * step[0], STEP * step[1])
            desc["workspace"].update(left_center=lc, right_center=rc)
            desc.pop("default_posture", None)
            _write(tmp, desc)
            tried[step] = _quick_residual(_load(tmp))
            echo(f"  workspace centres {lc}, {rc}: quick check {tried[step] * 1000:.3f} mm")
        return tried[step]

    try:
        here, refused = (0.0, 0.0), set()
        for h in (1.0, 0.5, 0.25):                     # the step, in units of STEP: refined
            for _ in range(int(4 * MAX_STEPS / h)):    # bounded: the search ends by itself
                if quick(here) <= QUICK_TOL and here not in refused:
                    done = _confirm(desc, shoulders, scale, here, tmp, path, echo)
                    if done is not None:
                        return done
                    refused.add(here)                  # the training set missed: go on
                nbrs = [(here[0] + a * h, here[1] + b * h) for a in (-1, 0, 1) for b in (-1, 0, 1)
                        if (a, b) != (0, 0) and (here[0] + a * h, here[1] + b * h) not in refused
                        and max(abs(here[0] + a * h), abs(here[1] + b * h)) <= MAX_STEPS]
                if not nbrs:
                    break
                best = min(nbrs, key=quick)
                if quick(best) >= quick(here) and here not in refused:
                    break                              # a local minimum at this step: refine
                here = best
        if here not in refused:                        # above the margin: the training set decides
            done = _confirm(desc, shoulders, scale, here, tmp, path, echo)
            if done is not None:
                return done
        lc, rc = _rule_centres(shoulders, scale, STEP * here[0], STEP * here[1])
        desc["workspace"].update(left_center=lc, right_center=rc)
        desc.pop("default_posture", None)
        _write(tmp, desc)
        training_set(_load(tmp))         # raises, naming hands, offsets and binding limits
        raise KinematicsError(f"no workspace candidate passed (closest "
                              f"{tried[here] * 1000:.2f} mm)")
    finally:
        if tmp.exists():
            tmp.unlink()


def _confirm(desc, shoulders, scale, step, tmp: Path, path: Path, echo):
    """Solve the default posture at candidate ``step`` and generate the training set; on success
    the yaml is moved to ``path`` (returned), else None."""
    from torchrc.data import training_set

    lc, rc = _rule_centres(shoulders, scale, STEP * step[0], STEP * step[1])
    desc["workspace"].update(left_center=lc, right_center=rc)
    desc.pop("default_posture", None)
    _write(tmp, desc)
    desc["default_posture"] = _default_posture(_load(tmp))
    _write(tmp, desc)
    try:
        ts = training_set(_load(tmp))
    except KinematicsError as exc:
        echo(f"    refused by the training set: {exc}")
        return None
    echo(f"  training set reached: residual max {float(ts.residual.max()) * 1e6:.2f} µm")
    os.replace(tmp, path)
    echo(f"wrote {path}")
    return path


# ----------------------------------------------------------------------------- checking
def fk_vs_pinocchio(robot: ToolKinematics, n: int = 200, seed: int = 0) -> float | None:
    """The largest distance between ``robot.tool_tips`` and pinocchio's FK of the same URDF.

    Locked joints applied, tool frame and an offset included, over ``n`` uniform random
    postures.

    Parameters
    ----------
    robot : ToolKinematics
        The robot (a description's).
    n : int, default 200
        Random postures.
    seed : int, default 0
        Their seed.

    Returns
    -------
    float or None
        The distance (m); ``None`` when pinocchio is not installed.
    """
    try:
        import pinocchio as pin
    except ImportError:
        return None
    d = robot.description
    model = pin.buildModelFromUrdf(str(d.urdf))
    data = model.createData()
    g = torch.Generator().manual_seed(seed)
    q = robot.lower + (robot.upper - robot.lower) * torch.rand(n, robot.dof, generator=g,
                                                                dtype=torch.float64)
    off = torch.tensor([[0.05, 0.02, -0.03], [0.04, -0.01, 0.02]], dtype=torch.float64)
    e = robot.tool_tips(q, off.expand(n, 2, 3))
    tools = d.tools or (torch.eye(4, dtype=torch.float64),) * 2
    worst = 0.0
    for i in range(n):
        qp = pin.neutral(model)
        for jn, v in {**d.locked, **dict(zip(robot.joint_names, q[i].tolist()))}.items():
            jnt = model.joints[model.getJointId(jn)]
            if jnt.nq == 1:
                qp[jnt.idx_q] = v
            else:                                      # continuous: (cos, sin)
                qp[jnt.idx_q:jnt.idx_q + 2] = [math.cos(v), math.sin(v)]
        for jn, (master, k, c) in robot.mimic.items():
            val = {**d.locked, **dict(zip(robot.joint_names, q[i].tolist()))}.get(master)
            jid = model.getJointId(jn)
            if val is not None and jid < model.njoints and model.joints[jid].nq == 1:
                qp[model.joints[jid].idx_q] = k * val + c
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        for h, tip in enumerate(d.tips):
            M = data.oMf[model.getFrameId(tip)]
            Rm, pm = torch.tensor(M.rotation), torch.tensor(M.translation)
            ref = pm + Rm @ tools[h][:3, 3] + Rm @ tools[h][:3, :3] @ off[h]
            worst = max(worst, float((e[i, h] - ref).norm()))
    return worst


def check(path: str | os.PathLike, *, echo: Callable[[str], object] = print) -> dict:
    """Verify a robot.yaml: FK vs pinocchio, the controller on the training pattern per offset
    and hand, binding limits.

    Parameters
    ----------
    path : str or os.PathLike
        The robot.yaml.
    echo : callable, default print
        The report's lines.

    Returns
    -------
    dict
        ``{"fk_max", "residual": {offset: [left, right]}, "binding": {offset: [...]},
        "reachable"}`` (m).

    Raises
    ------
    KinematicsError
        The workspace is not reachable (raised after printing the report).
    """
    from torchrc.data import placement, training_set
    from torchrc.data.groundtruth import UNREACHABLE
    from torchrc.robot.reach import binding_limits, describe_binding

    robot = _load(Path(path))
    echo(f"{robot.name}: {robot.dof} active joints {robot.joint_names}")
    fk = fk_vs_pinocchio(robot)
    echo("FK vs pinocchio: " + ("pinocchio not installed (pip install pin)" if fk is None
                                else f"max tool-tip distance {fk:.2e} m over 200 postures"))
    ws = placement(robot)
    ts = training_set(robot, pattern=ws.training_pattern(), offsets=ws.train_offsets)
    out = {"fk_max": fk, "residual": {}, "binding": {}}
    echo("controller on the training pattern (max residual per offset and hand):")
    for name in ts.names:
        sl = ts.segment(name)
        r = ts.residual[sl]
        out["residual"][name] = [float(r[:, 0].max()), float(r[:, 1].max())]
        b = [binding_limits(robot, ts.d[sl], hand=h) for h in (0, 1)]
        out["binding"][name] = b
        echo(f"  {name:8s} left {out['residual'][name][0] * 1000:8.4f} mm   right "
             f"{out['residual'][name][1] * 1000:8.4f} mm")
        for h, hand in enumerate(("left", "right")):
            if b[h]:
                echo(f"           {hand}: {describe_binding(b[h])}")
    out["reachable"] = float(ts.residual.max()) <= UNREACHABLE
    if not out["reachable"]:
        training_set(robot)                    # the error naming hands, offsets, limits
    echo("reachable: every training offset within "
         f"{UNREACHABLE * 1000:.0f} mm (max {float(ts.residual.max()) * 1e6:.2f} µm)")
    return out


# ----------------------------------------------------------------------------- command line
def main(argv: Sequence[str] | None) -> None:
    """``torchrc robot init URDF --left-tip L --right-tip R [--out DIR]`` /
    ``torchrc robot check robot.yaml``.

    Parameters
    ----------
    argv : sequence of str or None
        The command's arguments (``None``: ``sys.argv[1:]``).
    """
    ap = argparse.ArgumentParser(prog="torchrc robot", description="write or check a robot.yaml")
    sub = ap.add_subparsers(dest="what", required=True)
    a = sub.add_parser("init", help="write a robot.yaml for a URDF (module torchrc.wizard)")
    a.add_argument("urdf")
    a.add_argument("--left-tip", required=True, help="the left wrist link")
    a.add_argument("--right-tip", required=True, help="the right wrist link")
    a.add_argument("--out", default=None, help="folder for robot.yaml (default: ./<robot name>)")
    a.add_argument("--name", default=None, help="the robot's name (default: the URDF's)")
    a.add_argument("--active", default=None, help="comma-separated active joints (default: "
                   "the joints between the root and the tips)")
    c = sub.add_parser("check", help="FK vs pinocchio, controller residual per offset and hand, "
                       "binding joint limits")
    c.add_argument("yaml")
    args = ap.parse_args(argv)
    if args.what == "init":
        active = [s.strip() for s in args.active.split(",") if s.strip()] if args.active else None
        init(args.urdf, args.left_tip, args.right_tip, args.out, name=args.name, active=active)
    else:
        check(args.yaml)
