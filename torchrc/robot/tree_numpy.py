"""The numpy route of :class:`torchrc.robot.tree.KinematicTree` for small CPU batches.

At batch ≤ 8 torch's per-operation overhead dominates the tree's arithmetic; :class:`NumpyTree`
evaluates the same tree (built from the public :meth:`KinematicTree.motion` description) with a
handful of batched numpy products, and — when the robot's C kernel is available
(:mod:`torchrc.robot.native`, float64) — in one C call. Equal to the torch route to float
rounding (another order of the products); tests: ``tests/test_fast_step.py``,
``tests/test_kinematics.py``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from torchrc.robot import native

if TYPE_CHECKING:
    from torchrc.robot.tree import KinematicTree

__all__ = ["NumpyTree"]


class NumpyTree:
    """The same tree evaluated with numpy on the CPU, for small batches (no torch-op overhead).

    Only the moving frames above the tips are nodes; fixed frames are folded into constant
    transforms C (from the nearest moving ancestor): W_node = W_anchor · C · M(θ), and the tool
    tip e_h = W_tip(h) · [d_h; 1] with W_tip = W_anchor · C_tip. Requested ``extra`` frames are
    fixed nodes below their anchors too (their ancestors become nodes). The products down the tree are
    formed by pointer jumping (ceil(log2 depth) batched products over all nodes, not one per
    depth). Arrays are node-major (N, B, ...).
    """

    def __init__(self, tree: KinematicTree, extra: tuple = ()):
        mo = tree.motion()
        S = mo.static.detach().cpu().numpy()
        dt = S.dtype
        parent, n = tree.parent, tree.dof
        motion = mo.frames
        outs = list(tree.tip_index) + list(extra)                          # output frames
        up = {i for t in outs for i in _path(parent, t)}                   # frames above them
        frames = [f for f in range(len(parent)) if f in up and f in motion]

        def anchor(f):  # nearest moving ancestor of frame f, and the fixed transform to f
            C, i = S[f], parent[f]
            while i >= 0 and i not in frames:
                C, i = S[i] @ C, parent[i]
            return i, C

        anc = {f: anchor(f) for f in frames}
        nodes = frames
        pos = {f: k for k, f in enumerate(nodes)}
        N = len(nodes)
        C = np.stack([anc[f][1] for f in nodes])
        mi = [motion.index(f) for f in nodes]          # motion index: < n actuated, else mimic
        axes = mo.axes.detach().cpu().numpy()[mi]
        rev = np.array([mo.revolute[m] for m in mi])
        K = np.zeros((N, 3, 3), dt)
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
        K = (K - K.transpose(0, 2, 1)) * rev[:, None, None]
        # the tips (and extra frames) are fixed nodes N, N + 1, ... below their anchors; the last
        # node is the identity
        tips = [anchor(t) if t not in pos else (t, np.eye(4, dtype=dt)) for t in outs]
        E = len(outs)
        M = N + E + 1
        # local transform (flattened) = [sin θ, 1 - cos θ, s, 1] @ basis (M, 4, 16)
        basis = np.zeros((M, 4, 4, 4), dt)
        basis[:N, 0, :3, :3] = C[:, :3, :3] @ K
        basis[:N, 1, :3, :3] = C[:, :3, :3] @ K @ K
        basis[:N, 2, :3, 3] = (C[:, :3, :3] @ axes[:, :, None])[..., 0] * ~rev[:, None]
        basis[:N, 3] = C
        basis[N:N + E, 3] = np.stack([c for _, c in tips])
        basis[N + E, 3] = np.eye(4)
        self.basis = basis.reshape(M, 1, 4, 16)
        self.axes = axes[:, None, :, None]                                  # (N, 1, 3, 1)
        # q -> node angles (mimic: k·q_master + c); node columns -> joint columns
        self.src = np.array([mo.source[m] for m in mi] + [0] * (E + 1))
        kc = np.array([mo.affine[m] for m in mi] + [(0.0, 0.0)] * (E + 1), dt).reshape(M, 2)
        self.affine = (kc[:, :1].copy(), kc[:, 1:].copy()) if tree.n_mimic else None
        cm = np.zeros((N, n), dt)
        for i, m in enumerate(mi):
            cm[i, mo.source[m]] += mo.affine[m][0]
        self.colmap = cm
        # world transforms by pointer jumping: W <- W[jump_r] · W, r = 0 .. ceil(log2 depth)
        # (jump_r: the ancestor 2^r levels up, or the identity), all nodes at once per round
        par = [pos[anc[f][0]] if anc[f][0] >= 0 else M - 1 for f in nodes]
        par += [pos.get(a, M - 1) for a, _ in tips] + [M - 1]
        self.parent_node = np.array(par)
        jump, self.jumps = par, []
        while any(j != M - 1 for j in jump):
            self.jumps.append(np.array(jump))
            jump = [jump[j] for j in jump]
        above = np.array([[float(f in _path(parent, t)) for f in nodes] for t in tree.tip_index],
                         dt)[:, :, None, None]                               # (2, N, 1, 1)
        self.rev_mask = above * rev[None, :, None, None]
        self.pris_mask = above * ~rev[None, :, None, None] if (~rev).any() else None
        G = np.zeros((3, 9), dt)                  # a (.., 3) @ G (3, 9) = vec([a]x)
        G[2, 1], G[1, 2], G[2, 3], G[0, 5], G[1, 6], G[0, 7] = -1, 1, 1, -1, -1, 1
        self.G = G
        self.N, self.E, self.n, self.dtype = N, E, n, dt
        self._coef = {}
        self.native = None
        if dt == np.float64:
            lib = native.load()
            if lib is not None:
                self.native = native.NativeTree(
                    lib, src=self.src, affine=self.affine, basis=self.basis,
                    parent=self.parent_node, axes=axes, rev_mask=self.rev_mask,
                    pris_mask=self.pris_mask, colmap=cm, N=N, E=E)

    def tips_and_jacobian(self, q, d, jacobian: bool = True, compiled: bool = True):
        """q (B, n), d (B, 2, 3) numpy -> tips (B, 2, 3), J (B, 6, n) (or None)[, the extra
        frames' world transforms (E - 2, B, 4, 4) when there are any]."""
        B, N, M = q.shape[0], self.N, self.N + self.E + 1
        if compiled and self.native is not None:
            tips, J, W = self.native(q, d, jacobian)
            return (tips, J, W[N + 2:N + self.E]) if self.E > 2 else (tips, J)
        coef = self._coef.get(B)
        if coef is None:
            coef = self._coef[B] = np.ones((M, B, 1, 4), self.dtype)
        th = q.T[self.src]                                                  # (M, B)
        if self.affine is not None:
            th = th * self.affine[0] + self.affine[1]
        c = coef[:, :, 0]
        np.sin(th, out=c[..., 0])
        np.cos(th, out=c[..., 1])
        np.subtract(1.0, c[..., 1], out=c[..., 1])
        c[..., 2] = th
        W = (coef @ self.basis).reshape(M, B, 4, 4)                         # local transforms
        for j in self.jumps:
            W = W[j] @ W
        Wt = W[N:N + 2]                                                     # (2, B, 4, 4)
        e = (Wt[..., :3, :3] @ d.transpose(1, 0, 2)[..., None])[..., 0] + Wt[..., :3, 3]
        et = e.transpose(1, 0, 2)
        extra = (W[N + 2:N + self.E],) if self.E > 2 else ()
        if not jacobian:
            return (et, None, *extra)
        W = W[:N]
        a = W[..., :3, :3] @ self.axes                                      # (N, B, 3, 1)
        Ax = (a[..., 0] @ self.G).reshape(N, B, 3, 3)
        lever = e[:, None, :, :, None] - W[None, :, :, :3, 3:]              # (2, N, B, 3, 1)
        col = (Ax @ lever) * self.rev_mask[..., None]                       # a × (e - p)
        if self.pris_mask is not None:
            col += a * self.pris_mask[..., None]
        J = col[..., 0].transpose(2, 0, 3, 1).reshape(B, 6, N) @ self.colmap
        return (et, J, *extra)


def _path(parent, f) -> list[int]:
    """Frame f and its ancestors."""
    out = []
    while f >= 0:
        out.append(f)
        f = parent[f]
    return out

