"""The native (numba) evaluation of the kinematic tree: every node, the tool tips, the Jacobian.

At batch 1 torch's per-operation overhead dominates the tree's few hundred multiply-adds, so the
fast route evaluates the same tree (built from the public ``KinematicTree.motion``
description) in compiled loops (``torchrc.jit.njit``, cached in torchrc's private folder).
Only the moving frames above the output frames are nodes; fixed frames are folded into constant
transforms C (from the nearest moving ancestor). Per node i (parents before children) and
sample, with θ = k_i q[src_i] + c_i (mimic joints: k, c)::

    L_i   = sin θ B_i0 + (1 - cos θ) B_i1 + θ B_i2 + B_i3     local transform (4x4), B from C
    W_i   = W_par(i) L_i                                      world transform
    e_h   = R_{N+h} d_h + p_{N+h}                             tool tip h = 0, 1 (eq. 1)
    a_i   = R_i axis_i,   col_hi = rev_hi a_i × (e_h - p_i) + pris_hi a_i
    J[3h + r, j] = Σ_i col_hi[r] colmap[i, j]                 (6, n) tool-tip Jacobian

Nodes ``N, N + 1`` are the tool-tip links, ``N + 2, ...`` the requested extra frames (e.g. the
gaze joint's parent), the last node the identity. Equal to the torch route
(``KinematicTree.tips_and_jacobian``) to float rounding; ``tests/test_native.py``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from torchrc.jit import njit

if TYPE_CHECKING:
    from torchrc.robot.tree import KinematicTree

__all__ = ["NativeTree", "TreeArrays", "checked_kernel", "fk", "jacobian", "tree_kernel"]


class TreeArrays(NamedTuple):
    """The flattened tree (M = N + E + 1 nodes) the kernels read."""

    src: np.ndarray      # (M,) int64 joint (column of q) of each node
    kc: np.ndarray       # (M, 2) θ = k q[src] + c
    basis: np.ndarray    # (M, 4, 16) local transform = [sin θ, 1 - cos θ, θ, 1] @ basis
    par: np.ndarray      # (M,) int64 parent node (M - 1: the identity)
    axes: np.ndarray     # (N, 3) joint axis in its frame
    rev: np.ndarray      # (2, N) 1 where a revolute node is above tip h
    pris: np.ndarray     # (2, N) 1 where a prismatic node is above tip h
    colmap: np.ndarray   # (N, n) node -> joint columns (mimic multipliers summed)


@njit
def fk(t, q, W):
    """World transforms W (M, 16) of every node for one sample q (n,)."""
    M = t.src.shape[0]
    for k in range(16):
        W[M - 1, k] = 0.0
    W[M - 1, 0] = W[M - 1, 5] = W[M - 1, 10] = W[M - 1, 15] = 1.0
    L = np.empty(16)
    for i in range(M - 1):
        th = t.kc[i, 0] * q[t.src[i]] + t.kc[i, 1]
        c0, c1 = np.sin(th), 1.0 - np.cos(th)
        for k in range(16):
            L[k] = c0 * t.basis[i, 0, k] + c1 * t.basis[i, 1, k] + th * t.basis[i, 2, k] \
                + t.basis[i, 3, k]
        p = t.par[i]
        for r in range(4):
            for c in range(4):
                W[i, 4 * r + c] = W[p, 4 * r] * L[c] + W[p, 4 * r + 1] * L[4 + c] \
                    + W[p, 4 * r + 2] * L[8 + c] + W[p, 4 * r + 3] * L[12 + c]


@njit
def tips(t, W, d, e):
    """Tool tips e (2, 3) from the world transforms W (M, 16) and offsets d (2, 3)."""
    N = t.axes.shape[0]
    for h in range(2):
        T = W[N + h]
        for r in range(3):
            e[h, r] = T[4 * r] * d[h, 0] + T[4 * r + 1] * d[h, 1] + T[4 * r + 2] * d[h, 2] \
                + T[4 * r + 3]


@njit
def jacobian(t, W, e, J):
    """Tool-tip Jacobian J (6, n) from W (M, 16) and the tips e (2, 3)."""
    N, n = t.axes.shape[0], J.shape[1]
    J[:] = 0.0
    for i in range(N):
        T = W[i]
        a0 = T[0] * t.axes[i, 0] + T[1] * t.axes[i, 1] + T[2] * t.axes[i, 2]
        a1 = T[4] * t.axes[i, 0] + T[5] * t.axes[i, 1] + T[6] * t.axes[i, 2]
        a2 = T[8] * t.axes[i, 0] + T[9] * t.axes[i, 1] + T[10] * t.axes[i, 2]
        for h in range(2):
            rv, pr = t.rev[h, i], t.pris[h, i]
            if rv == 0.0 and pr == 0.0:
                continue
            l0, l1, l2 = e[h, 0] - T[3], e[h, 1] - T[7], e[h, 2] - T[11]
            c0 = rv * (a1 * l2 - a2 * l1) + pr * a0
            c1 = rv * (a2 * l0 - a0 * l2) + pr * a1
            c2 = rv * (a0 * l1 - a1 * l0) + pr * a2
            for j in range(n):
                m = t.colmap[i, j]
                if m != 0.0:
                    J[3 * h, j] += c0 * m
                    J[3 * h + 1, j] += c1 * m
                    J[3 * h + 2, j] += c2 * m


@njit
def tree_kernel(t, q, d, want_jacobian, e_out, J_out, W_out):
    """q (B, n), d (B, 2, 3) -> e_out (B, 2, 3), J_out (B, 6, n) (if ``want_jacobian``),
    W_out (E - 2, B, 16) the extra frames."""
    M = t.src.shape[0]
    N = t.axes.shape[0]
    W = np.empty((M, 16))
    for b in range(q.shape[0]):
        fk(t, q[b], W)
        tips(t, W, d[b], e_out[b])
        if want_jacobian:
            jacobian(t, W, e_out[b], J_out[b])
        for k in range(W_out.shape[0]):
            W_out[k, b] = W[N + 2 + k]


@njit
def checked_kernel(t, q, d, want_jacobian, e_out, J_out):
    """The tensor API's batch kernel: q (..., n), d (..., 2, 3) or (2, 3) (one offset pair for
    every sample), any number of leading dimensions (C order) -> e_out (..., 2, 3),
    J_out (..., 6, n) (if ``want_jacobian``). Checks the inputs first: returns 1 if q holds NaN
    or inf, 2 if d does (nothing computed), else 0."""
    qf, df = q.reshape(-1), d.reshape(-1)
    for k in range(qf.shape[0]):
        if not np.isfinite(qf[k]):
            return 1
    for k in range(df.shape[0]):
        if not np.isfinite(df[k]):
            return 2
    n = t.colmap.shape[1]
    B = qf.shape[0] // n
    qb, db = qf.reshape(B, n), df.reshape(-1, 2, 3)
    eb = e_out.reshape(B, 2, 3)
    Jb = J_out.reshape(-1, 6, n)
    W = np.empty((t.src.shape[0], 16))
    for b in range(B):
        fk(t, qb[b], W)
        tips(t, W, db[b if db.shape[0] > 1 else 0], eb[b])
        if want_jacobian:
            jacobian(t, W, eb[b], Jb[b])
    return 0


class NativeTree:
    """A ``KinematicTree`` flattened for the native kernels.

    ``arrays`` is the ``TreeArrays`` the kernels take; ``N`` moving nodes, ``E`` output
    frames (the two tool-tip links and ``extra``).

    Parameters
    ----------
    tree : KinematicTree
        The tree (its public ``motion`` description).
    extra : tuple of int, default ()
        Further output frames (positions in the tree's level order), e.g. the gaze joint's
        parent.
    """

    def __init__(self, tree: KinematicTree, extra: tuple[int, ...] = ()) -> None:
        mo = tree.motion()
        S = mo.static.detach().cpu().numpy().astype(np.float64)
        parent, n = tree.parent, tree.dof
        motion = mo.frames
        outs = list(tree.tip_index) + list(extra)                          # output frames
        up = {i for t in outs for i in _path(parent, t)}                   # frames above them
        nodes = [f for f in range(len(parent)) if f in up and f in motion]

        def anchor(f):  # nearest moving ancestor of frame f, and the fixed transform to f
            C, i = S[f], parent[f]
            while i >= 0 and i not in nodes:
                C, i = S[i] @ C, parent[i]
            return i, C

        pos = {f: k for k, f in enumerate(nodes)}
        N, E = len(nodes), len(outs)
        M = N + E + 1
        anc = [anchor(f) for f in nodes]
        C = np.stack([c for _, c in anc]) if N else np.zeros((0, 4, 4))
        mi = [motion.index(f) for f in nodes]          # motion index: < n actuated, else mimic
        axes = mo.axes.detach().cpu().numpy().astype(np.float64)[mi].reshape(N, 3)
        rev = np.array([mo.revolute[m] for m in mi], dtype=bool)
        K = np.zeros((N, 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
        K = (K - K.transpose(0, 2, 1)) * rev[:, None, None]
        outs_anc = [anchor(f) if f not in pos else (f, np.eye(4)) for f in outs]
        basis = np.zeros((M, 4, 4, 4))
        basis[:N, 0, :3, :3] = C[:, :3, :3] @ K
        basis[:N, 1, :3, :3] = C[:, :3, :3] @ K @ K
        basis[:N, 2, :3, 3] = (C[:, :3, :3] @ axes[:, :, None])[..., 0] * ~rev[:, None]
        basis[:N, 3] = C
        basis[N:N + E, 3] = np.stack([c for _, c in outs_anc])
        basis[M - 1, 3] = np.eye(4)
        kc = np.array([mo.affine[m] for m in mi] + [(0.0, 0.0)] * (E + 1)).reshape(M, 2)
        colmap = np.zeros((N, n))
        for i, m in enumerate(mi):
            colmap[i, mo.source[m]] += mo.affine[m][0]
        par = [pos[a] if a >= 0 else M - 1 for a, _ in anc]
        par += [pos.get(a, M - 1) for a, _ in outs_anc] + [M - 1]
        above = np.array([[float(f in _path(parent, t)) for f in nodes] for t in tree.tip_index])
        self.arrays = TreeArrays(
            src=np.array([mo.source[m] for m in mi] + [0] * (E + 1), dtype=np.int64),
            kc=np.ascontiguousarray(kc), basis=np.ascontiguousarray(basis.reshape(M, 4, 16)),
            par=np.array(par, dtype=np.int64), axes=np.ascontiguousarray(axes),
            rev=np.ascontiguousarray(above * rev), pris=np.ascontiguousarray(above * ~rev),
            colmap=colmap)
        self.N, self.E, self.n = N, E, n
        self._entry = None
        self._checked: dict = {}

    def __getstate__(self) -> dict:
        """A copy's or pickle's state: the compiled entry points dropped (they do not pickle;
        a copy makes its own at its first call).

        Returns
        -------
        dict
            The attributes, without the compiled entries.
        """
        return {**self.__dict__, "_entry": None, "_checked": {}}

    def checked(self, q: np.ndarray, d: np.ndarray, e: np.ndarray, J: np.ndarray,
                jacobian: bool) -> int:
        """``checked_kernel`` on C-contiguous float64 arrays (the caller allocates e, J).

        One compiled entry point per combination of array ranks.

        Parameters
        ----------
        q : numpy.ndarray, shape (..., n)
            Joint angles.
        d : numpy.ndarray, shape (..., 2, 3) or (2, 3)
            Tool offsets (one pair for every sample, or one per sample).
        e : numpy.ndarray, shape (..., 2, 3)
            Receives the tool tips.
        J : numpy.ndarray, shape (..., 6, n) or (0, 6, 1)
            Receives the Jacobian (if ``jacobian``).
        jacobian : bool
            Compute J.

        Returns
        -------
        int
            0, or 1 / 2 when q / d holds NaN or inf (nothing computed).
        """
        key = (q.ndim, d.ndim, e.ndim, J.ndim)
        fn = self._checked.get(key)
        if fn is None:
            fn = self._checked[key] = checked_kernel.entry(self.arrays, q, d, True, e, J)
        return fn(self.arrays, q, d, jacobian, e, J)

    def tips_and_jacobian(self, q: np.ndarray, d: np.ndarray, jacobian: bool = True) -> tuple:
        """Tool tips, Jacobian and the extra frames of a batch.

        Parameters
        ----------
        q : numpy.ndarray, shape (B, n)
            Joint angles (converted to float64).
        d : numpy.ndarray, shape (B, 2, 3)
            Tool offsets.
        jacobian : bool, default True
            Compute J.

        Returns
        -------
        tuple of numpy.ndarray
            tips (B, 2, 3), J (B, 6, n) or None, and the extra frames' world transforms
            (E - 2, B, 4, 4) when there are any; float64.

        Raises
        ------
        ValueError
            Wrong ranks.
        """
        B = q.shape[0]
        q = np.ascontiguousarray(q, np.float64)
        d = np.ascontiguousarray(d, np.float64)
        if q.ndim != 2 or d.ndim != 3:
            raise ValueError("the native tree needs q (B, n) and d (B, 2, 3)")
        e = np.empty((B, 2, 3))
        J = np.empty((B, 6, self.n) if jacobian else (0, 6, self.n))
        W = np.empty((self.E - 2, B, 16))
        args = (self.arrays, q, d, bool(jacobian), e, J, W)
        if self._entry is None:      # the argument types are fixed: skip numba's dispatch
            self._entry = tree_kernel.entry(*args)
        self._entry(*args)
        out = (e, J if jacobian else None)
        return (*out, W.reshape(self.E - 2, B, 4, 4)) if self.E > 2 else out


def _path(parent, f) -> list[int]:
    """Frame f and its ancestors."""
    out = []
    while f >= 0:
        out.append(f)
        f = parent[f]
    return out
