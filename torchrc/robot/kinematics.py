"""Tool-tip kinematics of a two-armed robot: ONE forward kinematics on pytorch-kinematics' tree.

A ``ToolKinematics`` wraps one URDF, read and parsed once (``torchrc.robot.urdf``). The
kinematic tree is pytorch-kinematics' parsed ``Chain``; it is evaluated by ``KinematicTree``
(``torchrc.robot.tree``: every frame in one level-order pass, tool tips and Jacobians), in torch
for batches, on numpy for small CPU batches (<= ``FAST_BATCH``, where torch's per-op overhead
dominates). Inputs that require gradients go through pytorch-kinematics' own differentiable
forward kinematics of the same chain instead (the reference; equal to the tree to float rounding).

Eq. (1) of the paper, for each hand h in [left, right]::

    e_h = F^w_h(q) + T^0_W,h(q) · d_h

with F^w the wrist point, T^0_W the wrist frame's rotation (3x3) and d the tool-tip offset given in
the wrist frame W. Shapes: ``q (..., n)``, ``offsets (..., 2, 3)`` -> ``(..., 2, 3)``; leading
dimensions broadcast.

Limits: ``lower``/``upper`` (n,) joint positions and ``velocity_limit`` (n,) the largest joint
speed |q̇| (rad/s or m/s) from the URDF's ``<limit velocity=...>`` (``default_velocity`` where
the URDF gives none or 0).

Computation happens in the robot's dtype/device (float64 by default: the robot is the
ground-truth reference); inputs of other float dtypes are cast in and results cast back.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
import torch

from torchrc.devices import check_device
from torchrc.robot.errors import KinematicsError, UnknownNameError
from torchrc.robot.tree import KinematicTree
from torchrc.robot.urdf import read_urdf
from torchrc.types import TensorLike

__all__ = ["KinematicsError", "ToolKinematics", "real_tensor"]

#: joint speed (rad/s or m/s) for a joint whose URDF gives no (or a zero) velocity limit
DEFAULT_VELOCITY = 2.0
#: largest batch evaluated on numpy (CPU, no grad): below it torch's per-op overhead dominates
FAST_BATCH = 8
_NO_JACOBIAN = np.zeros((0, 6, 1))


def _check_finite(name: str, t: torch.Tensor) -> None:
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf")


def real_tensor(x: TensorLike, name: str, dtype: torch.dtype | None = None) -> torch.Tensor:
    """``x`` as a tensor of real numbers.

    Parameters
    ----------
    x : TensorLike
        A tensor (returned as it is) or array-like (converted).
    name : str
        What ``x`` is, for the error message.
    dtype : torch.dtype, optional
        dtype of a converted array-like.

    Returns
    -------
    torch.Tensor
        ``x`` as a tensor.

    Raises
    ------
    ValueError
        Bool or complex values (which torch would silently turn into 0/1 or drop the imaginary
        part of), or values that are not numbers.
    """
    if isinstance(x, torch.Tensor):
        if x.dtype == torch.bool or x.is_complex():
            raise ValueError(f"{name} must be real numbers, got dtype {x.dtype}")
        return x
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be real numbers: {exc}") from exc
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be real numbers, got {arr.dtype} values")
    return torch.as_tensor(arr, dtype=dtype)


def _check_dtype(dtype) -> torch.dtype:
    if not isinstance(dtype, torch.dtype) or not dtype.is_floating_point:
        raise KinematicsError(f"dtype must be floating (torch.float64 or torch.float32), got "
                              f"{dtype}")
    return dtype


class ToolKinematics:
    """Forward kinematics and Jacobians of both tool tips of a humanoid (eq. 1).

    Parameters
    ----------
    urdf : str or os.PathLike
        Path to a URDF file.
    left_tip, right_tip : str
        Names of the left and right wrist links (frame W: x along the forearm, out of the hand).
    joint_names : sequence of str, optional
        Order of the actuated joints (the network's output order); default the URDF's order.
        Must name every actuated joint exactly once.
    dtype : torch.dtype, default torch.float64
        dtype of the kinematics.
    device : str or torch.device, default "cpu"
        Device of the kinematics.
    name : str, optional
        A short name for reports (default: the URDF's robot name).
    default_velocity : float, default DEFAULT_VELOCITY
        Velocity limit of joints whose URDF gives none.
    exact_origins : bool, default False
        Take the joint origins from the URDF text in float64 instead of pytorch-kinematics'
        float32 parse (which differs by up to ~1e-7 m; the shipped data and results use
        pytorch-kinematics' numbers, the default). The autograd reference keeps
        pytorch-kinematics' origins.
    locked : dict of str to float, optional
        Joints fixed at that position (they are not among ``joint_names``;
        ``torchrc.robot.urdf``); mimics of a locked joint are locked with it.
    tools : pair of (4, 4) TensorLike, optional
        (left, right) transforms from each tip link to its tool frame W; the tool-tip reference
        frames are then ``<tip>__W`` (``tip_links``), the URDF's links stay in ``wrist_links``.
    velocity_limits : dict of str to float, optional
        ``{joint: |q̇| max}`` replacing the URDF's.

    Raises
    ------
    UnknownNameError
        A tip link or joint name that the URDF does not have.
    KinematicsError
        Joints without finite limits, a tip below no actuated joint, a bad dtype or velocity.
    """

    def __init__(self, urdf: str | os.PathLike, left_tip: str, right_tip: str,
                 joint_names: Sequence[str] | None = None, dtype: torch.dtype = torch.float64,
                 device: str | torch.device = "cpu", name: str | None = None,
                 default_velocity: float = DEFAULT_VELOCITY, exact_origins: bool = False,
                 locked: dict | None = None, tools: Sequence[TensorLike] | None = None,
                 velocity_limits: dict | None = None) -> None:
        _check_dtype(dtype)
        tool_map = {}
        if tools is not None:
            tool_map = {left_tip: (f"{left_tip}__W", tools[0]),
                        right_tip: (f"{right_tip}__W", tools[1])}
        model = read_urdf(urdf, locked=locked, tools=tool_map)
        path, chain = model.path, model.chain
        links = set(chain.get_link_names())
        for side, tip in (("left_tip", left_tip), ("right_tip", right_tip)):
            if tip not in links:
                raise UnknownNameError(
                    f"{side} link '{tip}' not in {path.name}; links are {sorted(links)}")
        self.path = path
        #: the URDF file's bytes as read (identifies the robot in cache keys)
        self.urdf_bytes = model.data
        self.name = name or model.name
        #: the URDF's wrist links; ``tip_links`` are the tool frames W (the same without ``tools``)
        self.wrist_links = (left_tip, right_tip)
        self.tip_links = tuple(tool_map[t][0] for t in self.wrist_links) if tool_map else \
            (left_tip, right_tip)
        #: what a description changed beyond the URDF (locked joints, tool frames, velocities);
        #: empty for a plain URDF (part of the data cache keys when not empty)
        self.adaptations = {}
        if locked:
            self.adaptations["locked"] = {k: float(v) for k, v in sorted(locked.items())}
        if tools is not None:
            self.adaptations["tools"] = [torch.as_tensor(t, dtype=torch.float64) for t in tools]
        if velocity_limits:
            self.adaptations["velocity"] = {k: float(v) for k, v in sorted(velocity_limits.items())}
        if exact_origins and self.adaptations:
            self.adaptations["exact_origins"] = True
        #: controller defaults of a robot description ({} for a plain URDF): default_posture,
        #: weights (dicts by joint name)
        self.controller_defaults: dict = {}
        #: the workspace of a robot description (``torchrc.robot.description.Workspace``) or None
        self.workspace = None
        self.mimic = dict(model.mimic)
        chain_names = chain.get_joint_parameter_names()
        actuated = [n for n in chain_names if n not in self.mimic]
        names = list(joint_names) if joint_names is not None else list(actuated)
        for n in names:
            if n in self.mimic:
                raise UnknownNameError(f"joint '{n}' mimics '{self.mimic[n][0]}' in {path.name}: "
                                       f"it follows it and is not actuated; joints are {actuated}")
        if sorted(names) != sorted(actuated) or len(set(names)) != len(names):
            raise UnknownNameError(
                f"joint_names must name each actuated joint of {path.name} once: "
                f"expected {actuated}, got {names}")
        self.joint_names: list[str] = names
        # pytorch-kinematics' parameters from q: q_chain[k] = mult[k] · q[src[k]] + off[k]
        src, mult, off = [], [], []
        for cn in chain_names:
            master, k, c = self.mimic.get(cn, (cn, 1.0, 0.0))
            src.append(names.index(master))
            mult.append(k)
            off.append(c)
        self._chain_src = torch.tensor(src)
        self._chain_affine = (mult, off) if self.mimic else None
        low, high = chain.get_joint_limits()
        vlow, vhigh = chain.get_joint_velocity_limits()
        idx = [chain_names.index(n) for n in names]
        for n, i in zip(names, idx):
            lo, hi = float(low[i]), float(high[i])
            if not (torch.isfinite(torch.tensor([lo, hi])).all() and lo < hi):
                raise KinematicsError(
                    f"joint '{n}' has limits ({lo}, {hi}); declare every moving joint revolute or "
                    "prismatic with explicit finite limits lower < upper")
        self._limits64 = (torch.tensor([float(low[i]) for i in idx], dtype=torch.float64),
                          torch.tensor([float(high[i]) for i in idx], dtype=torch.float64))
        vlo = torch.tensor([float(vlow[i]) for i in idx], dtype=torch.float64)
        vhi = torch.tensor([float(vhigh[i]) for i in idx], dtype=torch.float64)
        vlo = torch.where(vlo == 0, torch.full_like(vlo, default_velocity), vlo)
        vhi = torch.where(vhi == 0, torch.full_like(vhi, default_velocity), vhi)
        self._velocity64 = torch.minimum(vlo.abs(), vhi.abs())
        for n, v in (velocity_limits or {}).items():
            if n not in names:
                raise UnknownNameError(f"velocity limit for '{n}', which is not an active joint; "
                                       f"joints are {names}")
            if not (float(v) > 0 and np.isfinite(float(v))):
                raise KinematicsError(f"velocity limit of '{n}' must be finite and > 0, got {v}")
            self._velocity64[names.index(n)] = float(v)
        self._chain = chain
        self._origins = model.origins if exact_origins else None
        #: what loading adapted in the URDF (continuous joints given limits, a floating base fixed)
        self.notes = list(model.notes)
        self.to(dtype=dtype, device=device)
        for side, tip, mask in zip(("left_tip", "right_tip"), self.wrist_links,
                                   self.tree.tip_mask):
            if not bool(mask.any()):
                raise KinematicsError(f"{side} link '{tip}' is not below any actuated joint of "
                                      f"{path.name}")

    # ------------------------------------------------------------------ basics
    @property
    def dof(self) -> int:
        """Number of actuated joints n."""
        return len(self.joint_names)

    @property
    def dtype(self) -> torch.dtype:
        """dtype the kinematics compute in."""
        return self._chain.dtype

    @property
    def device(self) -> torch.device:
        """Device the kinematics compute on."""
        return torch.device(self._chain.device)

    def to(self, dtype: torch.dtype | None = None,
           device: str | torch.device | None = None) -> ToolKinematics:
        """Move the kinematics and limits (in place).

        Parameters
        ----------
        dtype : torch.dtype, optional
            New floating dtype (unchanged if None).
        device : str or torch.device, optional
            New device (unchanged if None).

        Returns
        -------
        ToolKinematics
            self.

        Raises
        ------
        KinematicsError
            A dtype that is not floating.
        """
        check_device(device)
        if dtype is not None:
            _check_dtype(dtype)
        self._chain = self._chain.to(dtype=dtype, device=device)
        dt, dev = self.dtype, self.device
        #: the fast evaluation of the kinematic tree (see ``torchrc.robot.tree``)
        self.tree = KinematicTree(self._chain, self.joint_names, self.tip_links, self.mimic,
                                  self._origins)
        self.lower = self._limits64[0].to(dtype=dt).to(dev)
        self.upper = self._limits64[1].to(dtype=dt).to(dev)
        #: (n,) largest joint speed |q̇| per joint (rad/s or m/s)
        self.velocity_limit = self._velocity64.to(dtype=dt).to(dev)
        self._chain_src = self._chain_src.to(dev)
        self._dtype, self._dof, self._cpu = dt, self.dof, dev.type == "cpu"
        self._route = None      # the native tree (built on the first small CPU batch)
        self._ref_order = self._chain.get_frame_indices(*self.tree.frame_names).to(dev)
        self._ref_tips = self._chain.get_frame_indices(*self.tip_links).to(dev)
        if self._chain_affine is not None:
            mult, off = self._chain_affine
            self._chain_affine = (torch.as_tensor(mult, dtype=dt, device=dev),
                                  torch.as_tensor(off, dtype=dt, device=dev))
        return self

    def __repr__(self) -> str:
        return (f"ToolKinematics(name={self.name!r}, dof={self.dof}, tips={self.tip_links}, "
                f"dtype={self.dtype})")

    def clamp(self, q: TensorLike) -> torch.Tensor:
        """Clamp joint angles into ``[lower, upper]``.

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.

        Returns
        -------
        torch.Tensor, shape (..., n)
            The clamped angles.

        Raises
        ------
        ValueError
            A wrong shape, NaN or inf.
        """
        q = self._check_q(q)
        return torch.clamp(q, self.lower.to(q), self.upper.to(q))

    def within_limits(self, q: TensorLike, tol: float = 1e-9) -> torch.Tensor:
        """Whether every joint of q is inside its limits.

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.
        tol : float, default 1e-9
            Allowed excess beyond a limit.

        Returns
        -------
        torch.Tensor, shape (...)
            bool.

        Raises
        ------
        ValueError
            A wrong shape, NaN or inf.
        """
        q = self._check_q(q)
        return ((q >= self.lower.to(q) - tol) & (q <= self.upper.to(q) + tol)).all(-1)

    # ------------------------------------------------------------------ checks
    def _check_q(self, q) -> torch.Tensor:
        q = real_tensor(q, "q", self.dtype)
        if not q.is_floating_point():
            q = q.to(self.dtype)
        if q.ndim == 0 or q.shape[-1] != self.dof:
            raise ValueError(f"q must have shape (..., {self.dof}), got {tuple(q.shape)}")
        _check_finite("q", q)
        return q

    def _check_offsets(self, offsets, like: torch.Tensor) -> torch.Tensor:
        offsets = real_tensor(offsets, "offsets", like.dtype)
        if offsets.ndim < 2 or offsets.shape[-2:] != (2, 3):
            raise ValueError(f"offsets must have shape (..., 2, 3), got {tuple(offsets.shape)}")
        _check_finite("offsets", offsets)
        return offsets.to(like)

    def _prepare(self, q, offsets):
        """Validate, broadcast and flatten: -> q (B, n), d (B, 2, 3) in robot dtype, batch shape."""
        q = self._check_q(q)
        d = self._check_offsets(offsets, q)
        try:
            batch = torch.broadcast_shapes(q.shape[:-1], d.shape[:-2])
        except RuntimeError as exc:
            raise ValueError(
                f"batch shapes of q {tuple(q.shape[:-1])} and offsets {tuple(d.shape[:-2])} "
                "do not broadcast"
            ) from exc
        qb = q.expand(*batch, self.dof).reshape(-1, self.dof).to(self.dtype)
        db = d.expand(*batch, 2, 3).reshape(-1, 2, 3).to(self.dtype)
        return qb.to(self.device), db.to(self.device), batch, q

    def _fast(self, q, offsets, jacobian: bool):
        """The native route for small CPU float64 batches without gradients: -> (tips, J or
        None) as tensors, or None when the torch route applies. One compiled call that also
        checks q and offsets for NaN/inf (``ValueError`` naming the input)."""
        if not (type(q) is torch.Tensor and type(offsets) is torch.Tensor):
            return None
        n, dt = self._dof, self._dtype
        if (q.dtype is not dt or offsets.dtype is not dt or not self._cpu
                or not q.is_cpu or not offsets.is_cpu or q.requires_grad or offsets.requires_grad or q.ndim == 0
                or q.shape[-1] != n or offsets.ndim < 2 or q.numel() > n * FAST_BATCH):
            return None
        batch, ds = q.shape[:-1], offsets.shape[:-2]
        if (ds != batch and ds) or offsets.shape[-2:] != (2, 3):
            return None
        qn, dn = q.numpy(), offsets.numpy()
        if not qn.flags.c_contiguous or dt is not torch.float64:   # computed in float64
            qn = np.ascontiguousarray(qn, np.float64)
        if not dn.flags.c_contiguous or dt is not torch.float64:
            dn = np.ascontiguousarray(dn, np.float64)
        e = np.empty((*batch, 2, 3))
        J = np.empty((*batch, 6, n)) if jacobian else _NO_JACOBIAN
        route = self._route
        if route is None:
            route = self._route = self.tree.native_route(())
        rc = route.checked(qn, dn, e, J, jacobian)
        if rc:
            raise ValueError(f"{('q', 'offsets')[rc - 1]} contains NaN or inf")
        if dt is not torch.float64:                  # returned in the robot's dtype
            return (torch.from_numpy(e).to(dt),
                    torch.from_numpy(J).to(dt) if jacobian else None)
        return torch.from_numpy(e), (torch.from_numpy(J) if jacobian else None)

    @staticmethod
    def _needs_grad(*ts) -> bool:
        return torch.is_grad_enabled() and any(t.requires_grad for t in ts)

    # ------------------------------------------------------------------ reference (autograd)
    def _chain_q(self, qb: torch.Tensor) -> torch.Tensor:
        """Our q (B, n) -> pytorch-kinematics' joint parameters (mimic joints filled in)."""
        qc = qb[:, self._chain_src]
        if self._chain_affine is not None:
            qc = qc * self._chain_affine[0] + self._chain_affine[1]
        return qc

    def reference_frames(self, q: torch.Tensor) -> torch.Tensor:
        """All frames from pytorch-kinematics' own differentiable forward kinematics.

        Parameters
        ----------
        q : torch.Tensor, shape (B, n)
            Joint angles.

        Returns
        -------
        torch.Tensor, shape (F, B, 4, 4)
            World transforms in ``frame_names`` order.
        """
        T = self._chain.forward_kinematics_tensor(self._chain_q(q), analytical_grad=False)
        return T[self._ref_order]

    def _reference_tips(self, qb):
        T = self._chain.forward_kinematics_tensor(self._chain_q(qb), analytical_grad=False)
        return T[self._ref_tips]                                              # (2, B, 4, 4)

    def reference_tool_tips(self, q: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """Eq. (1) through pytorch-kinematics' own (differentiable) forward kinematics.

        The reference of ``tool_tips`` (equal to float rounding).

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.
        offsets : TensorLike, shape (..., 2, 3)
            Tool-tip offsets d in the wrist frames; leading dimensions broadcast with q's.

        Returns
        -------
        torch.Tensor, shape (..., 2, 3)
            The tool tips [left, right].

        Raises
        ------
        ValueError
            Wrong shapes, NaN or inf, non-real values.
        """
        qb, db, batch, q = self._prepare(q, offsets)
        T = self._reference_tips(qb).transpose(0, 1)                          # (B, 2, 4, 4)
        e = T[..., :3, 3] + (T[..., :3, :3] @ db.unsqueeze(-1)).squeeze(-1)
        return e.reshape(*batch, 2, 3).to(q)

    # ------------------------------------------------------------------ kinematics
    def wrist_frames(self, q: TensorLike) -> torch.Tensor:
        """Homogeneous wrist transforms (world <- W).

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.

        Returns
        -------
        torch.Tensor, shape (..., 2, 4, 4)
            [left, right].

        Raises
        ------
        ValueError
            Wrong shapes, NaN or inf, non-real values.
        """
        q = self._check_q(q)
        batch = q.shape[:-1]
        qb = q.reshape(-1, self.dof).to(device=self.device, dtype=self.dtype)
        if self._needs_grad(qb):
            T = self._reference_tips(qb).transpose(0, 1)
        else:
            T = self.tree.frames(qb)[self.tree.tip_index].transpose(0, 1).clone()
        return T.reshape(*batch, 2, 4, 4).to(q)

    def skeleton(self, q: TensorLike) -> tuple[torch.Tensor, list[tuple[int, int]]]:
        """Origins of every link frame and the tree's edges, for drawing stick figures.

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.

        Returns
        -------
        points : torch.Tensor, shape (..., F, 3)
            Frame origins in ``frame_names`` order.
        edges : list of (int, int)
            (parent, child) frame positions.

        Raises
        ------
        ValueError
            Wrong shapes, NaN or inf, non-real values.
        """
        q = self._check_q(q)
        batch = q.shape[:-1]
        qb = q.detach().reshape(-1, self.dof).to(device=self.device, dtype=self.dtype)
        pts = self.tree.frames(qb)[:, :, :3, 3].transpose(0, 1).reshape(*batch, -1, 3).to(q)
        return pts.clone(), self.tree.edges

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the tree, in its level order."""
        return list(self.tree.frame_names)

    def wrists(self, q: TensorLike) -> torch.Tensor:
        """Wrist points F^w(q).

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.

        Returns
        -------
        torch.Tensor, shape (..., 2, 3)
            [left, right].

        Raises
        ------
        ValueError
            Wrong shapes, NaN or inf, non-real values.
        """
        return self.wrist_frames(q)[..., :3, 3]

    def wrist_rotations(self, q: TensorLike) -> torch.Tensor:
        """Wrist orientations T^0_W(q).

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.

        Returns
        -------
        torch.Tensor, shape (..., 2, 3, 3)
            [left, right].

        Raises
        ------
        ValueError
            Wrong shapes, NaN or inf, non-real values.
        """
        return self.wrist_frames(q)[..., :3, :3]

    def tool_tips(self, q: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """Eq. (1): e = F^w(q) + T^0_W(q)·d.

        Small CPU batches (<= ``FAST_BATCH``) without gradients take the native route (one
        compiled call, ``torchrc.robot.native``); inputs that require gradients go through
        pytorch-kinematics (differentiable).

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.
        offsets : TensorLike, shape (..., 2, 3)
            Tool-tip offsets d in the wrist frames; leading dimensions broadcast with q's.

        Returns
        -------
        torch.Tensor, shape (..., 2, 3)
            The tool tips [left, right], in q's dtype.

        Raises
        ------
        ValueError
            Wrong shapes, NaN or inf, non-real values.
        """
        fast = self._fast(q, offsets, jacobian=False)
        if fast is not None:
            return fast[0]
        qb, db, batch, q = self._prepare(q, offsets)
        if self._needs_grad(qb, db):
            return self.reference_tool_tips(q, offsets)
        return self.tree.tips(qb, db).reshape(*batch, 2, 3).to(q)

    def tool_tips_and_jacobian(self, q: TensorLike,
                               offsets: TensorLike) -> tuple[torch.Tensor, torch.Tensor]:
        """Tool tips and their positional Jacobian from one FK pass.

        The geometric Jacobian column of joint j for tip h is (``torchrc.robot.tree``)::

            J[h, :, j] = z_j × (e_h − p_j)   revolute,     z_j   prismatic,
                         0                   if j is not an ancestor of tip h,

        with z_j the joint axis and p_j the joint frame origin in world coordinates. Rows are
        [left x, y, z, right x, y, z]; columns follow ``joint_names``; a joint that moves neither
        tip (the head) has a zero column. Not differentiable (use ``tool_tips`` with autograd).
        Small CPU batches (<= ``FAST_BATCH``) are one native call.

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.
        offsets : TensorLike, shape (..., 2, 3)
            Tool-tip offsets d in the wrist frames; leading dimensions broadcast with q's.

        Returns
        -------
        tips : torch.Tensor, shape (..., 2, 3)
            The tool tips.
        J : torch.Tensor, shape (..., 6, n)
            d tips / d q.

        Raises
        ------
        ValueError
            Wrong shapes, NaN or inf, non-real values.
        """
        fast = self._fast(q, offsets, jacobian=True)
        if fast is not None:
            return fast
        qb, db, batch, q = self._prepare(q, offsets)
        with torch.no_grad():
            e, J, _ = self.tree.tips_and_jacobian(qb, db)
        return e.reshape(*batch, 2, 3).to(q), J.reshape(*batch, 6, self.dof).to(q)

    def jacobian(self, q: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """d e / d q of both tool tips (``tool_tips_and_jacobian``).

        Parameters
        ----------
        q : TensorLike, shape (..., n)
            Joint angles.
        offsets : TensorLike, shape (..., 2, 3)
            Tool-tip offsets d in the wrist frames; leading dimensions broadcast with q's.

        Returns
        -------
        torch.Tensor, shape (..., 6, n)
            The positional Jacobian.

        Raises
        ------
        ValueError
            Wrong shapes, NaN or inf, non-real values.
        """
        return self.tool_tips_and_jacobian(q, offsets)[1]
