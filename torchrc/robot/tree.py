"""The fast evaluation of pytorch-kinematics' parsed tree: every frame, tool tips, Jacobians.

pytorch-kinematics (pk) stays the source of the kinematic tree: frames, parents, joint types,
axes and static transforms are taken from its parsed ``Chain``. ``KinematicTree`` evaluates that
tree in one pass, level by level (all frames of one depth in one batched product), so both arms
share each 4x4 product::

    T_f(q)   = S_f · M_f(q_j(f))                 local transform of frame f (joint j(f))
    M(θ)     = [I + sin θ K + (1 - cos θ) K²   0; 0 1]    revolute, K = [a]x (Rodrigues)
    M(s)     = [I   s a; 0 1]                             prismatic
    W_f      = W_parent(f) · T_f                 world transform (level order)

S_f is the static transform (link offset · joint origin). In homogeneous, flattened form the local
transforms are T0 + sin θ·[S_R K] + (1 - cos θ)·[S_R K²] + s·[S_R a]: one batched product of the
per-frame coefficients with a per-frame basis.

Tool tips and Jacobian (eq. 1; rows [left x y z, right x y z], columns in joint order)::

    e_h       = W_tip(h) · [d_h; 1]
    J[h, :, j] = a_j × (e_h - p_j)   revolute,   a_j   prismatic,   0 if j is not above tip h

with a_j = R_f a the joint axis in the world frame. A ``<mimic>`` joint m (q_m = k·q_j + c) moves
its own frame with q_m and adds k times its column to its master j's column.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

if TYPE_CHECKING:
    import pytorch_kinematics as pk

    from torchrc.robot.native import NativeTree

__all__ = ["KinematicTree"]

_MOVING = {"revolute": 1, "continuous": 1, "prismatic": 2}


def _skew(a: torch.Tensor) -> torch.Tensor:
    z = a.new_zeros(())
    return torch.stack([torch.stack([z, -a[2], a[1]]), torch.stack([a[2], z, -a[0]]),
                        torch.stack([-a[1], a[0], z])])


class TreeMotion(NamedTuple):
    """What ``KinematicTree.motion`` returns (frames in the tree's level order)."""

    static: torch.Tensor                 # (F, 4, 4) each frame's transform from its parent at q = 0
    frames: list                         # (n + m,) frame of each motion: the n joints, then mimics
    axes: torch.Tensor                   # (n + m, 3) joint axis in its frame
    revolute: list                       # (n + m,) bool: revolute (else prismatic)
    source: list                         # (n + m,) the joint (column of q) each motion follows
    affine: list                         # (n + m,) (k, c): motion = k q[source] + c


class KinematicTree:
    """Forward kinematics of a pk ``Chain`` (in its dtype/device), batched over B.

    Parameters
    ----------
    chain : pytorch_kinematics.Chain
        The parsed chain (already moved to the wanted dtype/device).
    joint_names : sequence of str
        The actuated joints, in the robot's order (n).
    tip_links : sequence of str
        The two tool-tip reference links [left, right].
    mimic : mapping, optional
        joint -> (master, multiplier, offset) for mimic joints (not in ``joint_names``).
    origins : mapping of str to torch.Tensor, optional
        joint -> 4x4 joint origins replacing pytorch-kinematics' (float32-parsed) ones, e.g.
        ``URDFModel.origins`` (float64 from the URDF text).

    Attributes
    ----------
    frame_names : list of str
        The F frames, in level order.
    parent : list of int
        Each frame's parent position (-1 for the root).
    tip_index : list of int
        The frame positions of the two tip links.
    tip_mask : torch.Tensor, shape (2, n)
        1 where a joint moves a tip.
    revolute : torch.Tensor, shape (n,)
        True for a revolute joint (else prismatic).
    """

    def __init__(self, chain: pk.Chain, joint_names: Sequence[str], tip_links: Sequence[str],
                 mimic: Mapping[str, tuple[str, float, float]] | None = None,
                 origins: Mapping[str, torch.Tensor] | None = None) -> None:  # fmt: skip
        mimic = dict(mimic or {})
        dt, dev = chain.dtype, torch.device(chain.device)
        names = list(joint_names)
        self.dof = n = len(names)
        self.dtype, self.device = dt, dev
        frames = []  # (name, parent, depth, static 4x4, joint name, type, axis)

        def visit(frame, par, depth):
            m = torch.eye(4, dtype=dt, device=dev)
            if frame.link.offset is not None:
                m = m @ frame.link.offset.get_matrix()[0].to(dt)
            if origins is not None and frame.joint.name in origins:
                m = m @ origins[frame.joint.name].to(dtype=dt, device=dev)
            elif frame.joint.offset is not None:
                m = m @ frame.joint.offset.get_matrix()[0].to(dt)
            t = _MOVING.get(frame.joint.joint_type, 0)
            i = len(frames)
            frames.append((frame.name, par, depth, m, frame.joint.name if t else None, t,
                           torch.as_tensor(frame.joint.axis, dtype=dt, device=dev)))
            for ch in frame.children:
                visit(ch, i, depth + 1)

        visit(chain.find_frame(chain.get_frame_names(exclude_fixed=False)[0]), -1, 0)
        order = sorted(range(len(frames)), key=lambda i: (frames[i][2], i))   # level order
        pos = {i: k for k, i in enumerate(order)}
        F = len(order)
        self.frame_names = [frames[i][0] for i in order]
        self.parent = [pos[frames[i][1]] if frames[i][1] >= 0 else -1 for i in order]
        depth = [frames[i][2] for i in order]
        S = torch.stack([frames[i][3] for i in order])
        self._S = S
        S_R, S_p = S[:, :3, :3].contiguous(), S[:, :3, 3].contiguous()
        jname = [frames[i][4] for i in order]
        jtype = [frames[i][5] for i in order]
        axes = torch.stack([frames[i][6] for i in order])
        self.tip_index = [self.frame_names.index(t) for t in tip_links]
        frame_of = {j: f for f, j in enumerate(jname) if j is not None}
        self._joint_frame = frame_of
        missing = [j for j in names if j not in frame_of]
        if missing:
            raise KeyError(f"joints {missing} are not moving joints of the tree")
        # motion frames: the n actuated joints (joint order), then the mimic joints
        mim = [j for j in jname if j is not None and j in mimic]
        motion = [frame_of[j] for j in names] + [frame_of[j] for j in mim]
        self._motion_frames = torch.tensor(motion, device=dev)
        self._mimic_master = torch.tensor([names.index(mimic[j][0]) for j in mim],
                                          dtype=torch.long, device=dev)
        self._mimic_mult = torch.tensor([float(mimic[j][1]) for j in mim], dtype=dt, device=dev)
        self.n_mimic = len(mim)
        # per motion frame: the joint (column) it follows, q_frame = k·q_joint + c
        self._motion_src = list(range(n)) + [names.index(mimic[j][0]) for j in mim]
        self._motion_kc = [(1.0, 0.0)] * n + [(float(mimic[j][1]), float(mimic[j][2]))
                                              for j in mim]
        self._motion_is_rev = [jtype[f] == 1 for f in motion]

        def above(f, tip):  # frame f is the tip or one of its ancestors
            i = tip
            while i >= 0:
                if i == f:
                    return True
                i = self.parent[i]
            return False

        mmask = torch.tensor([[1.0 if above(f, t) else 0.0 for f in motion] for t in self.tip_index],
                             dtype=dt, device=dev)                            # (2, n + m)
        mask = mmask[:, :n].clone()
        if mim:
            mask.index_add_(1, self._mimic_master, mmask[:, n:])
            mask = (mask > 0).to(dt)
        self.tip_mask = mask
        self.revolute = torch.tensor([jtype[f] == 1 for f in motion[:n]], device=dev)
        self._motion_axes = axes[self._motion_frames]
        # levels: contiguous slices of the level order, with parent positions in the level above
        self.levels = []
        start = 0
        for d in range(max(depth) + 1):
            stop = start + depth.count(d)
            par = [self.parent[k] for k in range(start, stop)]
            prev_start = self.levels[-1][0] if self.levels else 0
            rel = [p - prev_start for p in par]
            prev_len = (self.levels[-1][1] - self.levels[-1][0]) if self.levels else 0
            gather = None if rel == list(range(prev_len)) else torch.tensor(rel, device=dev)
            self.levels.append((start, stop, gather))
            start = stop
        self._prev = {lv[0]: (self.levels[i - 1][0], self.levels[i - 1][1])
                      for i, lv in enumerate(self.levels) if i > 0}
        # per-frame constants of the batched local transforms
        rev = torch.tensor([t == 1 for t in jtype], dtype=dt, device=dev)
        pris = torch.tensor([t == 2 for t in jtype], dtype=dt, device=dev)
        K = torch.stack([_skew(a) for a in axes]) * rev[:, None, None]
        SR_K, SR_KK = S_R @ K, S_R @ K @ K     # rotation = S_R (I + sK + (1-c)K²)
        SRa = (S_R @ axes.unsqueeze(-1)).squeeze(-1)                      # prismatic direction
        basis = torch.zeros(F, 3, 4, 4, dtype=dt, device=dev)
        basis[:, 0, :3, :3] = SR_K
        basis[:, 1, :3, :3] = SR_KK
        basis[:, 2, :3, 3] = SRa * pris[:, None]
        self._basis = basis.view(F, 3, 16)
        tm = mmask[:, :, None, None]                                         # (2, n+m, 1, 1)
        isrev = torch.tensor([jtype[f] == 1 for f in motion], dtype=dt, device=dev)
        isrev = isrev[None, :, None, None]
        self._rev_mask = tm * isrev
        self._pris_mask = tm * (1 - isrev)
        # selection (n, 3F): q -> [revolute angles, revolute angles, prismatic displacements]
        sel = torch.zeros(n, 3, F, dtype=dt, device=dev)
        th0 = torch.zeros(3, F, dtype=dt, device=dev)
        for f, (j, t) in enumerate(zip(jname, jtype)):
            if t == 0:
                continue
            k, c = 1.0, 0.0
            if j in mimic:
                src, k, c = mimic[j]
                j = src
            rows = (0, 1) if t == 1 else (2,)
            for r in rows:
                sel[names.index(j), r, f] = k
                th0[r, f] = c
        self._sel = sel.view(n, 3 * F)
        self._th0 = th0.view(3 * F) if mim else None
        self._buf = None
        self._native: dict = {}
        T0 = torch.zeros(F, 4, 4, dtype=dt, device=dev)
        T0[:, :3, :3] = S_R
        T0[:, :3, 3] = S_p
        T0[:, 3, 3] = 1
        self._T0 = T0.view(F, 16)

    # ------------------------------------------------------------------ structure
    def motion(self) -> TreeMotion:
        """The static transforms and the moving joints of the tree, for other evaluations of
        it (the native route, ``torchrc.robot.native``)."""
        return TreeMotion(self._S, self._motion_frames.tolist(), self._motion_axes,
                          list(self._motion_is_rev), list(self._motion_src),
                          list(self._motion_kc))

    def frame_index(self, name: str) -> int:
        """Position of a link frame in the level order.

        Parameters
        ----------
        name : str
            A link name.

        Returns
        -------
        int
            Its position in ``frame_names``.
        """
        return self.frame_names.index(name)

    def joint_origin(self, joint: str) -> tuple[int, torch.Tensor]:
        """Where a joint sits in the tree.

        Parameters
        ----------
        joint : str
            A joint name.

        Returns
        -------
        tuple of (int, torch.Tensor)
            The position of the joint's parent frame and the joint frame's static 4x4 transform.
        """
        f = self._joint_frame[joint]
        return self.parent[f], self._S[f]

    @property
    def edges(self) -> list[tuple[int, int]]:
        """(parent, child) frame positions of the tree."""
        return [(p, c) for c, p in enumerate(self.parent) if p >= 0]

    # ------------------------------------------------------------------ evaluation (torch)
    def _buffers(self, B: int, like: torch.Tensor):
        """Preallocated work tensors and per-level views for batch size B (rebuilt on change)."""
        key = (B, like.dtype, like.device)
        if self._buf is not None and self._buf[0] == key:
            return self._buf[1]
        F = self._T0.shape[0]
        T = like.new_empty(F, B, 4, 4)
        out = like.new_empty(F, B, 4, 4)
        ops = []
        for start, stop, gather in self.levels[1:]:
            p0, p1 = self._prev[start]
            if gather is None:
                par, tmp = out[p0:p1].view(-1, 4, 4), None
            else:
                tmp = like.new_empty(len(gather), B, 4, 4)
                par = tmp.view(-1, 4, 4)
            ops.append((par, tmp, out[p0:p1], gather, T[start:stop].view(-1, 4, 4),
                        out[start:stop].view(-1, 4, 4)))
        bufs = (T, out, ops)
        self._buf = (key, bufs)
        return bufs

    def frames(self, q: torch.Tensor) -> torch.Tensor:
        """World transforms of every frame (level order).

        No autograd (preallocated buffers): the result lives in a reused buffer, valid until the
        next call with the same batch size.

        Parameters
        ----------
        q : torch.Tensor, shape (B, n)
            Joint angles.

        Returns
        -------
        torch.Tensor, shape (F, B, 4, 4)
            The frames' world transforms.
        """
        B = q.shape[0]
        F = self._T0.shape[0]
        T, out, ops = self._buffers(B, q)
        th = q @ self._sel
        if self._th0 is not None:
            th = th + self._th0
        th = th.T.reshape(3, F, B)                           # revolute angle (twice), prismatic d
        sc = torch.stack([torch.sin(th[0]), 1 - torch.cos(th[1]), th[2]], -1)   # (F, B, 3)
        # local transforms T0 + sin·[S_R K] + (1-cos)·[S_R K²] + d·[S_R a] (homogeneous)
        torch.add(self._T0[:, None], torch.bmm(sc, self._basis), out=T.view(F, B, 16))
        out[0].copy_(T[0])
        for par, tmp, src, gather, Tl, dst in ops:
            if tmp is not None:
                torch.index_select(src, 0, gather, out=tmp)
            torch.bmm(par, Tl, out=dst)
        return out

    def tips_and_jacobian(self, q: torch.Tensor,
                          d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Tool tips, their Jacobian and the frames.

        Parameters
        ----------
        q : torch.Tensor, shape (B, n)
            Joint angles.
        d : torch.Tensor, shape (B, 2, 3)
            Tool offsets.

        Returns
        -------
        tuple of torch.Tensor
            Tips (B, 2, 3), J (B, 6, n), frames (F, B, 4, 4).
        """
        B = q.shape[0]
        Tw = self.frames(q)
        Tt = Tw[self.tip_index]                                   # (2, B, 4, 4)
        dh = torch.cat([d.transpose(0, 1), d.new_ones(2, B, 1)], -1)  # homogeneous (2, B, 4)
        e = torch.bmm(Tt.view(-1, 4, 4), dh.reshape(-1, 4, 1)).view(2, B, 4)[..., :3]
        Tj = Tw[self._motion_frames]                              # (n + m, B, 4, 4)
        a = (Tj[..., :3, :3] * self._motion_axes[:, None, None, :]).sum(-1)   # (n + m, B, 3)
        lever = e.unsqueeze(1) - Tj[..., :3, 3]                   # (2, n + m, B, 3)
        col = torch.linalg.cross(a.unsqueeze(0), lever) * self._rev_mask \
            + a * self._pris_mask                                 # (2, n + m, B, 3)
        if self.n_mimic:
            n = self.dof
            col = col[:, :n].index_add(1, self._mimic_master,
                                       col[:, n:] * self._mimic_mult[None, :, None, None])
        J = col.permute(2, 0, 3, 1).reshape(B, 6, self.dof)
        return e.transpose(0, 1), J, Tw

    # ------------------------------------------------------------------ evaluation (native)
    def numpy_tips_and_jacobian(self, q: np.ndarray, d: np.ndarray, jacobian: bool = True,
                                frames: tuple[int, ...] = ()) -> tuple[np.ndarray | None, ...]:  # fmt: skip
        """``tips_and_jacobian`` on numpy arrays through the native route.

        Computed in float64 on the CPU (``torchrc.robot.native``), for small batches where
        torch's per-op overhead dominates; equal to ``tips_and_jacobian`` to float rounding.

        Parameters
        ----------
        q : numpy.ndarray, shape (B, n)
            Joint angles.
        d : numpy.ndarray, shape (B, 2, 3)
            Tool offsets.
        jacobian : bool, default True
            Also compute J.
        frames : tuple of int, default ()
            Positions (level order) of further frames whose world transforms are returned too
            (e.g. the gaze joint's parent).

        Returns
        -------
        tuple of numpy.ndarray
            Tips (B, 2, 3), J (B, 6, n) or None, and with ``frames`` their transforms
            (len(frames), B, 4, 4); in q's dtype.
        """
        out = self.native_route(frames).tips_and_jacobian(q, d, jacobian)
        if q.dtype != np.float64:     # computed in float64, returned in the caller's dtype
            out = tuple(None if a is None else a.astype(q.dtype) for a in out)
        return out

    def native_route(self, frames: tuple[int, ...] = ()) -> NativeTree:
        """The native evaluation of this tree (built once per ``frames`` and cached).

        Parameters
        ----------
        frames : tuple of int, default ()
            Positions of the extra frames it returns.

        Returns
        -------
        torchrc.robot.native.NativeTree
            The compiled evaluation.
        """
        from torchrc.robot.native import NativeTree

        frames = tuple(int(f) for f in frames)
        route = self._native.get(frames)
        if route is None:
            route = self._native[frames] = NativeTree(self, frames)
        return route

    def tips(self, q: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """The tool tips (eq. 1).

        Parameters
        ----------
        q : torch.Tensor, shape (B, n)
            Joint angles.
        d : torch.Tensor, shape (B, 2, 3)
            Tool offsets.

        Returns
        -------
        torch.Tensor, shape (B, 2, 3)
            The tool tips.
        """
        B = q.shape[0]
        Tt = self.frames(q)[self.tip_index]                       # (2, B, 4, 4)
        dh = torch.cat([d.transpose(0, 1), d.new_ones(2, B, 1)], -1)
        e = torch.bmm(Tt.view(-1, 4, 4), dh.reshape(-1, 4, 1)).view(2, B, 4)[..., :3]
        return e.transpose(0, 1)
