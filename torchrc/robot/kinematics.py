"""Tool-tip kinematics of a two-armed robot, on pytorch-kinematics.

A ``ToolKinematics`` wraps one URDF: a full pytorch-kinematics ``Chain`` (for the wrist frames of
both hands in one forward pass) and two ``SerialChain``s, root to left tip and root to right tip,
which share the hip joints (for the Jacobians). Their columns are mapped into the robot's joint
order by joint name.

Eq. (1) of the paper, for each hand h in [left, right]::

    e_h = F^w_h(q) + T^0_W,h(q) · d_h

with F^w the wrist point, T^0_W the wrist frame's rotation (3x3) and d the tool-tip offset given in
the wrist frame W. Shapes: ``q (..., n)``, ``offsets (..., 2, 3)`` -> ``(..., 2, 3)``; leading
dimensions broadcast.

Computation happens in the chain's dtype/device (float64 by default: the robot is the ground-truth
reference); inputs of other float dtypes are cast in and results cast back, differentiably.
"""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree

import pytorch_kinematics as pk
import torch

__all__ = ["ToolKinematics", "KinematicsError"]


class KinematicsError(ValueError):
    """A robot description or a kinematics query is invalid."""


def _check_finite(name: str, t: torch.Tensor) -> None:
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf")


class ToolKinematics:
    """Forward kinematics and Jacobians of both tool tips of a humanoid (eq. 1).

    Parameters
    ----------
    urdf : path to a URDF file.
    left_tip, right_tip : names of the left and right wrist links (frame W: x along the forearm,
        out of the hand).
    joint_names : optional order of the actuated joints (the network's output order); default the
        URDF's depth-first order. Must name every actuated joint exactly once.
    dtype, device : of the kinematic chains (float64, cpu by default).
    name : a short name for reports (default: the URDF's robot name).
    """

    def __init__(self, urdf, left_tip: str, right_tip: str, joint_names=None,
                 dtype=torch.float64, device="cpu", name: str | None = None):
        path = Path(urdf)
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        data = path.read_bytes()
        try:
            root = ElementTree.fromstring(data)
        except ElementTree.ParseError as exc:
            raise KinematicsError(f"{path} is not valid XML: {exc}") from exc
        if root.tag != "robot":
            raise KinematicsError(f"{path} is not a URDF: root element is <{root.tag}>, expected <robot>")
        try:
            chain = pk.build_chain_from_urdf(data)
        except Exception as exc:  # noqa: BLE001 - the parser raises many kinds
            raise KinematicsError(f"{path} could not be parsed as a URDF: {exc}") from exc
        links = set(chain.get_link_names())
        for side, tip in (("left_tip", left_tip), ("right_tip", right_tip)):
            if tip not in links:
                raise KeyError(f"{side} link '{tip}' not in {path.name}; links are {sorted(links)}")
        self.path = path
        self.name = name or root.get("name", path.stem)
        self.tip_links = (left_tip, right_tip)
        self._serial = [
            pk.build_serial_chain_from_urdf(data, tip).to(dtype=dtype, device=device)
            for tip in self.tip_links
        ]
        self._chain = chain.to(dtype=dtype, device=device)
        chain_names = self._chain.get_joint_parameter_names()
        names = list(joint_names) if joint_names is not None else list(chain_names)
        if sorted(names) != sorted(chain_names) or len(set(names)) != len(names):
            raise KeyError(
                f"joint_names must name each actuated joint of {path.name} once: "
                f"expected {chain_names}, got {names}"
            )
        self.joint_names: list[str] = names
        # permutation: our order -> full-chain order, and each serial chain's columns in our order
        self._to_chain = torch.tensor([names.index(n) for n in chain_names], device=device)
        self._cols = [
            torch.tensor([names.index(n) for n in s.get_joint_parameter_names()], device=device)
            for s in self._serial
        ]
        tip_idx = self._chain.get_frame_indices(*self.tip_links)
        self._tip_frames = tip_idx.to(device)
        self._from_chain = torch.argsort(self._to_chain)
        # (2, n_chain) 1 where a joint (chain order) is an ancestor of a tip
        self._tip_mask = self._chain._dof_ancestor_mask[:, tip_idx].T.contiguous()
        low, high = self._chain.get_joint_limits()
        low = torch.as_tensor(low, dtype=dtype)[torch.argsort(self._to_chain.cpu())]
        high = torch.as_tensor(high, dtype=dtype)[torch.argsort(self._to_chain.cpu())]
        for n, lo, hi in zip(names, low.tolist(), high.tolist()):
            if not (torch.isfinite(torch.tensor([lo, hi])).all() and lo < hi):
                raise KinematicsError(
                    f"joint '{n}' has limits ({lo}, {hi}); declare every moving joint revolute or "
                    "prismatic with explicit finite limits lower < upper"
                )
        self.lower = low.to(device)
        self.upper = high.to(device)

    # ------------------------------------------------------------------ basics
    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def dtype(self) -> torch.dtype:
        return self._chain.dtype

    @property
    def device(self) -> torch.device:
        return torch.device(self._chain.device)

    def to(self, dtype=None, device=None) -> ToolKinematics:
        """Move the chains and limits (in place); returns self."""
        self._chain = self._chain.to(dtype=dtype, device=device)
        self._serial = [s.to(dtype=dtype, device=device) for s in self._serial]
        dev = self._chain.device
        self.lower = self.lower.to(dtype=self.dtype, device=dev)
        self.upper = self.upper.to(dtype=self.dtype, device=dev)
        self._to_chain = self._to_chain.to(dev)
        self._from_chain = self._from_chain.to(dev)
        self._tip_mask = self._tip_mask.to(dtype=self.dtype, device=dev)
        self._cols = [c.to(dev) for c in self._cols]
        self._tip_frames = self._tip_frames.to(dev)
        return self

    def __repr__(self) -> str:
        return (f"ToolKinematics(name={self.name!r}, dof={self.dof}, tips={self.tip_links}, "
                f"dtype={self.dtype})")

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """Clamp joint angles ``(..., n)`` into ``[lower, upper]``."""
        q = self._check_q(q)
        return torch.clamp(q, self.lower.to(q), self.upper.to(q))

    def within_limits(self, q: torch.Tensor, tol: float = 1e-9) -> torch.Tensor:
        """Bool ``(...)``: every joint of q inside its limits (up to ``tol``)."""
        q = self._check_q(q)
        return ((q >= self.lower.to(q) - tol) & (q <= self.upper.to(q) + tol)).all(-1)

    # ------------------------------------------------------------------ checks
    def _check_q(self, q) -> torch.Tensor:
        if not isinstance(q, torch.Tensor):
            q = torch.as_tensor(q, dtype=self.dtype)
        if not q.is_floating_point():
            q = q.to(self.dtype)
        if q.ndim == 0 or q.shape[-1] != self.dof:
            raise ValueError(f"q must have shape (..., {self.dof}), got {tuple(q.shape)}")
        _check_finite("q", q)
        return q

    def _check_offsets(self, offsets, like: torch.Tensor) -> torch.Tensor:
        if not isinstance(offsets, torch.Tensor):
            offsets = torch.as_tensor(offsets, dtype=like.dtype)
        if offsets.ndim < 2 or offsets.shape[-2:] != (2, 3):
            raise ValueError(f"offsets must have shape (..., 2, 3), got {tuple(offsets.shape)}")
        _check_finite("offsets", offsets)
        return offsets.to(like)

    def _prepare(self, q, offsets):
        """Validate, broadcast and flatten: -> q (B, n), d (B, 2, 3) in chain dtype, batch shape."""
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

    # ------------------------------------------------------------------ kinematics
    def wrist_frames(self, q) -> torch.Tensor:
        """Homogeneous wrist transforms ``(..., 2, 4, 4)`` (world <- W), [left, right]."""
        q = self._check_q(q)
        batch = q.shape[:-1]
        qb = q.reshape(-1, self.dof).to(device=self.device, dtype=self.dtype)
        T = self._chain.forward_kinematics_tensor(qb[:, self._to_chain])  # (frames, B, 4, 4)
        T = T[self._tip_frames].transpose(0, 1)  # (B, 2, 4, 4)
        return T.reshape(*batch, 2, 4, 4).to(q)

    def skeleton(self, q):
        """Origins of every link frame ``(..., F, 3)`` and the tree's edges [(parent, child)].

        For drawing stick figures; frame order is pytorch-kinematics' (``self.frame_names``).
        """
        q = self._check_q(q)
        batch = q.shape[:-1]
        qb = q.reshape(-1, self.dof).to(device=self.device, dtype=self.dtype)
        T = self._chain.forward_kinematics_tensor(qb[:, self._to_chain])  # (F, B, 4, 4)
        pts = T[:, :, :3, 3].transpose(0, 1).reshape(*batch, -1, 3).to(q)
        edges = [(int(a[-2]), i) for i, a in enumerate(self._chain.parents_indices) if len(a) > 1]
        return pts, edges

    @property
    def frame_names(self) -> list[str]:
        return [self._chain.idx_to_frame[i] for i in range(len(self._chain.idx_to_frame))]

    def wrists(self, q) -> torch.Tensor:
        """Wrist points F^w(q): ``(..., n) -> (..., 2, 3)``."""
        return self.wrist_frames(q)[..., :3, 3]

    def wrist_rotations(self, q) -> torch.Tensor:
        """Wrist orientations T^0_W(q): ``(..., n) -> (..., 2, 3, 3)``."""
        return self.wrist_frames(q)[..., :3, :3]

    def tool_tips(self, q, offsets) -> torch.Tensor:
        """Eq. (1): e = F^w(q) + T^0_W(q)·d.  ``(..., n), (..., 2, 3) -> (..., 2, 3)``."""
        qb, db, batch, q = self._prepare(q, offsets)
        T = self._chain.forward_kinematics_tensor(qb[:, self._to_chain], analytical_grad=False)
        T = T[self._tip_frames].transpose(0, 1)  # (B, 2, 4, 4)
        e = T[..., :3, 3] + (T[..., :3, :3] @ db.unsqueeze(-1)).squeeze(-1)
        return e.reshape(*batch, 2, 3).to(q)

    def tool_tips_and_jacobian(self, q, offsets):
        """Tool tips ``(..., 2, 3)`` and positional Jacobian ``(..., 6, n)`` from one FK pass.

        One pytorch-kinematics forward pass of the whole tree gives every joint frame; the
        geometric Jacobian column of joint j for tip h is (as in pytorch-kinematics'
        ``SerialChain.jacobian_tensor``)::

            J[h, :, j] = z_j × (e_h − p_j)   revolute,     z_j   prismatic,
                         0                   if j is not an ancestor of tip h,

        with z_j the joint axis and p_j the joint frame origin in world coordinates. Rows are
        [left x, y, z, right x, y, z]; columns follow ``joint_names``; a joint that moves neither
        tip (the head) has a zero column. ``jacobian_serial`` computes the same from the two
        pytorch-kinematics serial chains (slower; the tests compare both).
        """
        qb, db, batch, q = self._prepare(q, offsets)
        c = self._chain
        T = c.forward_kinematics_tensor(qb[:, self._to_chain], analytical_grad=False)  # (F,B,4,4)
        Tt = T[self._tip_frames]                                               # (2, B, 4, 4)
        e = Tt[..., :3, 3] + (Tt[..., :3, :3] @ db.transpose(0, 1).unsqueeze(-1)).squeeze(-1)
        Tj = T[c._dof_frame_indices]                                           # (n, B, 4, 4)
        z = torch.einsum("nbij,nj->nbi", Tj[..., :3, :3], c.axes.to(Tj))       # (n, B, 3)
        lever = e.unsqueeze(1) - Tj[..., :3, 3].unsqueeze(0)                   # (2, n, B, 3)
        zz = z.unsqueeze(0).expand_as(lever)
        col = torch.where(c._dof_is_revolute.view(1, -1, 1, 1), torch.cross(zz, lever, dim=-1), zz)
        col = col * self._tip_mask.to(col).view(2, -1, 1, 1)                   # (2, n, B, 3)
        J = col.permute(2, 0, 3, 1).reshape(-1, 6, self.dof)[..., self._from_chain]
        e = e.transpose(0, 1)
        return e.reshape(*batch, 2, 3).to(q), J.reshape(*batch, 6, self.dof).to(q)

    def jacobian_serial(self, q, offsets) -> torch.Tensor:
        """The Jacobian ``(..., 6, n)`` from two pytorch-kinematics ``SerialChain.jacobian`` calls
        (root to each tip, tool offset as the Jacobian's point location), columns mapped into
        ``joint_names`` order by name. A reference for ``jacobian``."""
        qb, db, batch, q = self._prepare(q, offsets)
        J = qb.new_zeros(qb.shape[0], 6, self.dof)
        for h, (chain, cols) in enumerate(zip(self._serial, self._cols)):
            J[:, 3 * h:3 * h + 3, cols] = chain.jacobian(qb[:, cols], locations=db[:, h])[:, :3]
        return J.reshape(*batch, 6, self.dof).to(q)

    def jacobian(self, q, offsets) -> torch.Tensor:
        """d e / d q of both tool tips: ``(..., n), (..., 2, 3) -> (..., 6, n)``."""
        return self.tool_tips_and_jacobian(q, offsets)[1]
