"""Ground truth through the whole-body controller: the paper's training set and test motions.

Training set (paper section IV): for each training offset o_i (Table II, order default, x-off,
y-off, z-off) the controller tracks the training pattern e(t) (Fig. 4, 256 samples at 5 Hz) from
its default posture. One unrecorded cycle settles the controller, so the recorded cycle is
periodic (sample 256 continues smoothly into sample 1); then

    u_i(t) = (o_left, o_right, e_left(t), e_right(t)) ∈ R^12,   d_i(t) = q_i(t) ∈ R^15,

concatenated in time over the four offsets: u (1024, 12), d (1024, 15). All four offsets run as
one batch through the controller.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import torch

from torchrc.data.cache import cache_key, cached, robot_fingerprint
from torchrc.data.inputs import as_inputs
from torchrc.data.workspace import placement
from torchrc.robot.control import WholeBodyController
from torchrc.robot.errors import KinematicsError
from torchrc.robot.kinematics import ToolKinematics
from torchrc.types import TensorLike

__all__ = ["CHECK_SAMPLES", "TrainingSet", "check_sample", "default_controller", "ground_truth",
           "training_set"]

#: Samples of a cached entry whose forward kinematics is recomputed on load.
CHECK_SAMPLES = 16

_SETTLE = ("solve", "cycle", "none")
#: controller residual (m) on a robot's placed training pattern above which its workspace is
#: refused as unreachable
UNREACHABLE = 1e-3


@dataclass
class TrainingSet:
    """The paper's training data (float64, CPU).

    Parameters
    ----------
    u : Tensor, shape (T, 12)
        Network inputs [o_left, o_right, e_left, e_right].
    d : Tensor, shape (T, n_joints)
        Joint angles (the network's targets) in ``robot.joint_names`` order.
    targets : Tensor, shape (T, 2, 3)
        Left and right targets (m).
    offsets : Tensor, shape (T, 2, 3)
        Left and right tool offsets (m).
    names : list of str
        The offsets' names, one segment of ``segment_length`` samples each, in order.
    residual : Tensor, shape (T, 2)
        The controller's tool-tip error per hand (m).
    key : str
        The cache key.
    from_cache : bool
        Whether it was read from disk.
    """

    u: torch.Tensor
    d: torch.Tensor
    targets: torch.Tensor
    offsets: torch.Tensor
    names: list
    residual: torch.Tensor
    key: str = ""
    from_cache: bool = field(default=False, compare=False)

    def __len__(self) -> int:
        return self.u.shape[0]

    @property
    def segment_length(self) -> int:
        """Samples per constant-offset segment of ``u``/``d``."""
        return len(self) // len(self.names)

    def segment(self, name: str) -> slice:
        """The time slice of one offset's recording.

        Parameters
        ----------
        name : str
            One of ``names``.

        Returns
        -------
        slice
            Its samples in ``u``/``d``.

        Raises
        ------
        KeyError
            No offset of that name.
        """
        if name not in self.names:
            raise KeyError(f"no offset '{name}' in this training set; it has {self.names}")
        i = self.names.index(name)
        L = self.segment_length
        return slice(i * L, (i + 1) * L)


def default_controller(robot: ToolKinematics | None = None,
                       controller: WholeBodyController | None = None) -> WholeBodyController:
    """Resolve the (robot, controller) pair.

    Parameters
    ----------
    robot : ToolKinematics, optional
        Default ASIMO (when no controller is given either).
    controller : WholeBodyController, optional
        Default ``WholeBodyController(robot)``.

    Returns
    -------
    WholeBodyController
        ``controller``, or a default one for ``robot``.

    Raises
    ------
    TypeError
        ``controller`` or ``robot`` has the wrong type.
    ValueError
        ``controller`` controls a different robot than ``robot``.
    """
    if controller is not None:
        if not isinstance(controller, WholeBodyController):
            raise TypeError(
                f"controller must be a WholeBodyController, got {type(controller).__name__}")
        if robot is not None and controller.robot is not robot:
            raise ValueError("controller controls a different robot than the one given")
        return controller
    if robot is None:
        from torchrc.robot.load import load_robot
        robot = load_robot("asimo")
    if not isinstance(robot, ToolKinematics):
        raise TypeError(f"robot must be a ToolKinematics, got {type(robot).__name__}")
    return WholeBodyController(robot)


def check_sample(robot: ToolKinematics, q: TensorLike, targets: TensorLike, offsets: TensorLike,
                 residual: TensorLike, n: int = CHECK_SAMPLES) -> str:
    """Why cached ground truth is wrong, or ``""`` when it is right.

    The tool tips of ``n`` joint vectors spread over ``q`` are recomputed (eq. 1); their
    distances to ``targets`` must equal the stored ``residual`` to 1e-6 m (float64; 1e-4 m for a
    float32 robot).

    Parameters
    ----------
    robot : ToolKinematics
        The robot the data was generated for.
    q : TensorLike, shape (..., T, n_joints)
        Joint angles.
    targets : TensorLike, shape (..., T, 2, 3)
        Targets (m).
    offsets : TensorLike, shape (..., T, 2, 3)
        Tool offsets (m).
    residual : TensorLike, shape (..., T, 2)
        The stored tool-tip errors (m).
    n : int, default CHECK_SAMPLES
        Samples to recompute.

    Returns
    -------
    str
        The reason the data is wrong, or ``""``.
    """
    try:
        q = torch.as_tensor(q).reshape(-1, robot.dof)
        e = torch.as_tensor(targets).reshape(-1, 2, 3)
        o = torch.as_tensor(offsets).reshape(-1, 2, 3)
        r = torch.as_tensor(residual).reshape(-1, 2)
    except (RuntimeError, TypeError, ValueError) as exc:
        return f"its arrays do not fit the robot ({exc})"
    if not (q.shape[0] == e.shape[0] == o.shape[0] == r.shape[0]) or q.shape[0] == 0:
        return "its arrays have inconsistent lengths"
    idx = torch.linspace(0, q.shape[0] - 1, min(n, q.shape[0])).round().long()
    dt = robot.dtype
    tips = robot.tool_tips(q[idx].to(dt), o[idx].to(dt))
    dist = torch.linalg.vector_norm(tips - e[idx].to(dt), dim=-1)
    tol = 1e-6 if dt == torch.float64 else 1e-4
    gap = (dist - r[idx].to(dt)).abs()
    if not torch.isfinite(gap).all() or float(gap.max()) > tol:
        return (f"the forward kinematics of its joint angles misses the stored residual by "
                f"{float(gap.nan_to_num(float('inf')).max()):.3g} m (tampered or stale)")
    return ""


def training_set(robot: ToolKinematics | None = None,
                 controller: WholeBodyController | None = None, *,
                 pattern: TensorLike | None = None,
                 offsets: dict[str, TensorLike] | None = None, settle_cycles: int = 1,
                 cache: bool = True, cache_dir: str | os.PathLike | None = None) -> TrainingSet:
    """Generate (or load from the cache) the paper's training set.

    Parameters
    ----------
    robot : ToolKinematics, optional
        Default ASIMO.
    controller : WholeBodyController, optional
        Default ``WholeBodyController(robot)``.
    pattern : TensorLike, shape (P, 2, 3), optional
        Default the robot's placed ``training_pattern()``.
    offsets : dict of str to TensorLike (2, 3), optional
        Default its placed ``train_offsets`` (``torchrc.data.placement``; the paper's Table
        II for the ASIMO-like robot).
    settle_cycles : int, default 1
        Unrecorded cycles before the recorded one.
    cache : bool, default True
        Read and write the on-disk cache (``torchrc.data.cache``).
    cache_dir : str or os.PathLike, optional
        The cache folder.

    Returns
    -------
    TrainingSet
        T = len(offsets) · P samples (1024 for the paper).

    Raises
    ------
    KinematicsError
        The placed pattern is unreachable (the controller's residual exceeds 1 mm).
    """
    ctrl = default_controller(robot, controller)
    robot = ctrl.robot
    ws = placement(robot)       # the robot's workspace (the paper's for the ASIMO-like robot)
    pat = ws.training_pattern() if pattern is None else torch.as_tensor(pattern,
                                                                        dtype=torch.float64)
    if pat.ndim != 3 or pat.shape[1:] != (2, 3) or pat.shape[0] < 1:
        raise ValueError(f"pattern must have shape (P, 2, 3), got {tuple(pat.shape)}")
    if not torch.isfinite(pat).all():
        raise ValueError("pattern contains NaN or inf")
    offsets_given = offsets
    offsets = dict(ws.train_offsets if offsets is None else offsets)
    if not offsets:
        raise ValueError("offsets is empty: need at least one name -> (2, 3) offset")
    names = list(offsets)
    O = torch.stack([torch.as_tensor(offsets[k], dtype=torch.float64) for k in names])
    if O.shape[1:] != (2, 3):
        raise ValueError(f"every offset must have shape (2, 3), got {tuple(O.shape[1:])}")
    if not torch.isfinite(O).all():
        raise ValueError("offsets contain NaN or inf")
    if isinstance(settle_cycles, bool) or not isinstance(settle_cycles, int) or settle_cycles < 0:
        raise ValueError(f"settle_cycles must be an int >= 0, got {settle_cycles!r}")
    key = cache_key(kind="training_set", robot=robot_fingerprint(robot, ctrl.urdf_bytes),
                    controller=ctrl.settings.as_dict(), pattern=pat, names=names, offsets=O,
                    settle_cycles=settle_cycles)

    def build() -> dict:
        P, K = pat.shape[0], len(names)
        seq = pat.repeat(settle_cycles + 1, 1, 1)                      # (C·P, 2, 3)
        q, res = ctrl.track(seq.expand(K, *seq.shape), O, return_residual=True)
        q, res = q[:, -P:], res[:, -P:]                                # the recorded cycle
        targets = pat.expand(K, P, 2, 3).reshape(K * P, 2, 3)
        offs = O[:, None].expand(K, P, 2, 3).reshape(K * P, 2, 3)
        return {"d": q.reshape(K * P, -1).to(torch.float64).cpu(),
                "residual": res.reshape(K * P, 2).to(torch.float64).cpu(),
                "targets": targets.clone(), "offsets": offs.clone(), "names": names}

    def verify(data: dict) -> str:
        K, P = len(names), pat.shape[0]
        try:
            same = (list(data["names"]) == names
                    and torch.equal(data["targets"], pat.expand(K, P, 2, 3).reshape(K * P, 2, 3))
                    and torch.equal(data["offsets"], O[:, None].expand(K, P, 2, 3)
                                    .reshape(K * P, 2, 3)))
        except (KeyError, TypeError, RuntimeError):
            same = False
        if not same:
            return "its targets or offsets are not the ones its key stands for"
        return check_sample(robot, data["d"], data["targets"], data["offsets"], data["residual"])

    data, hit = cached("training_set", key, build, directory=cache_dir, enabled=cache,
                       verify=verify)
    worst = float(data["residual"].max())
    if pattern is None and offsets_given is None and worst > UNREACHABLE:
        raise KinematicsError(_unreachable(robot, ws, data, UNREACHABLE))
    u = as_inputs(data["targets"], data["offsets"], dtype=torch.float64)
    return TrainingSet(u=u, d=data["d"], targets=data["targets"], offsets=data["offsets"],
                       names=list(data["names"]), residual=data["residual"], key=key,
                       from_cache=hit)


def _unreachable(robot, ws, data: dict, tol: float) -> str:
    """The error for an unreachable workspace: each (offset, hand) the controller misses by more
    than ``tol`` with its worst miss, and the joint limits that bind on those samples."""
    from torchrc.robot.reach import binding_limits, describe_binding

    res, names = data["residual"], list(data["names"])
    P = res.shape[0] // len(names)
    misses = []
    for i, name in enumerate(names):
        for h, hand in enumerate(("left", "right")):
            r = res[i * P:(i + 1) * P, h]
            bad = r > tol
            if bad.any():
                q = data["d"][i * P:(i + 1) * P][bad]
                misses.append((float(r.max()), f"{hand} hand, offset {name} "
                               f"{[round(v, 4) for v in data['offsets'][i * P, h].tolist()]}: "
                               f"misses by up to {float(r.max()) * 1000:.1f} mm on "
                               f"{int(bad.sum())}/{P} samples; "
                               f"{describe_binding(binding_limits(robot, q, hand=h))}"))
    misses.sort(key=lambda m: -m[0])
    more = f"; and {len(misses) - 3} more (offset, hand) pairs" if len(misses) > 3 else ""
    return (f"robot '{robot.name}': its workspace is not reachable (centres {ws.left_center}, "
            f"{ws.right_center}, scale {ws.scale}): " + "; ".join(m[1] for m in misses[:3])
            + more
            + ". Move the workspace centres (away from the binding limits), lower its scale, or "
            "run 'torchrc robot check' / 'torchrc robot init' to place it")


@torch.no_grad()
def ground_truth(targets: TensorLike, offsets: TensorLike, robot: ToolKinematics | None = None,
                 controller: WholeBodyController | None = None, *, settle: str = "solve",
                 return_residual: bool = False, cache: bool = False,
                 cache_dir: str | os.PathLike | None = None,
                 ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Ground-truth joint angles of any target motion, through the controller.

    Parameters
    ----------
    targets : TensorLike, shape (T, 2, 3) or (B, T, 2, 3)
        Left and right targets (m).
    offsets : TensorLike
        As ``WholeBodyController.track`` accepts them: (2, 3), (T, 2, 3); batched also
        (B, 2, 3), (B, T, 2, 3).
    robot : ToolKinematics, optional
        Default ASIMO.
    controller : WholeBodyController, optional
        Default ``WholeBodyController(robot)``.
    settle : {"solve", "cycle", "none"}
        ``"solve"`` (default): start from the converged posture on the first target, so there
        is no initial approach (every sample is within tolerance on reachable targets);
        ``"cycle"``: run the motion once unrecorded first (for closed motions such as circles:
        the recorded cycle is then periodic, like the training set); ``"none"``: start from the
        default posture (the first samples include the approach).
    return_residual : bool, default False
        Also return the residual.
    cache : bool, default False
        Store the result on disk keyed by robot, controller, targets and offsets.
    cache_dir : str or os.PathLike, optional
        The cache folder.

    Returns
    -------
    q : Tensor, shape (T, n_joints) or (B, T, n_joints)
        Joint angles, float64.
    residual : Tensor, shape (..., T, 2)
        The tool-tip errors (m); only with ``return_residual``.

    Raises
    ------
    ValueError
        ``settle`` is not one of the three.
    """
    ctrl = default_controller(robot, controller)
    if settle not in _SETTLE:
        raise ValueError(f"settle must be one of {_SETTLE}, got {settle!r}")
    x, d, batched = ctrl.prepare_sequence(targets, offsets)       # (B, T, 2, 3) each

    def build() -> dict:
        if settle == "solve":
            q0 = ctrl.solve(x[:, 0], d[:, 0])
            q, res = ctrl.track(x, d, q0, return_residual=True)
        elif settle == "cycle":
            T = x.shape[1]
            q, res = ctrl.track(torch.cat([x, x], 1), torch.cat([d, d], 1), return_residual=True)
            q, res = q[:, T:], res[:, T:]
        else:
            q, res = ctrl.track(x, d, return_residual=True)
        return {"q": q.cpu(), "residual": res.cpu()}

    key = cache_key(kind="ground_truth", robot=robot_fingerprint(ctrl.robot, ctrl.urdf_bytes),
                    controller=ctrl.settings.as_dict(), targets=x, offsets=d, settle=settle)
    def verify(data: dict) -> str:
        try:
            return check_sample(ctrl.robot, data["q"], x, d.expand_as(x), data["residual"])
        except KeyError as exc:
            return f"it has no {exc}"

    data, _ = cached("ground_truth", key, build, directory=cache_dir, enabled=cache,
                     verify=verify)
    q, res = data["q"], data["residual"]
    if not batched:
        q, res = q[0], res[0]
    ctrl.last_residual = res
    return (q, res) if return_residual else q
