"""The fast route of ``WholeBodyController.step`` for small CPU batches (numpy, or one C call).

At batch 1 one controller step is ~30 small tensor operations, and torch's per-operation
overhead (µs each) dominates the arithmetic (a 6×6 solve, 15-joint products). This route runs the
SAME step on numpy arrays — the equations of the module docstring of
:mod:`torchrc.robot.control`, term by term, in the same order — with the tree's numpy forward
kinematics (:meth:`KinematicTree.numpy_tips_and_jacobian`). Like ``torch.optim``'s ``foreach``
and single-tensor implementations, it sits next to the reference and is chosen by a flag
(``WholeBodyController(..., backend="auto"|"numpy"|"torch")``); the tests hold it equal to the
torch route to float rounding (another order of the products), including locked joints, the
velocity limit and the gaze. The torch route stays the default of the controller, so the ground
truth of the paper runs is bit-identical. When the robot's C kernel is available (float64) the
whole step runs in one call of it (:class:`torchrc.robot.native.NativeStep`, ``ctrl_step`` in
``kernel.c``: the same equations again, tested equal to both); ``compiled = False`` forces the
numpy operations. Timings: ``scripts/bench_hybrid.py``.

One step on q (B, n), targets x_d (B, 2, 3), offsets d (B, 2, 3)::

    err = x_d - F(q, d)                      (B, 6);  λ² = λ₀² + c_e |err|²
    z   = α m ⊙ ((q_def - q) + κ p(q))       posture pull + limit avoidance, m = task joints
    dq  = W⁻¹Jᵀ[(JW⁻¹Jᵀ + λ²I)⁻¹ err - (JW⁻¹Jᵀ + εI)⁻¹ J z] + z
          (twice when a joint would leave its limits: those are locked onto them)
    dq <- dq / max(1, max_j |dq_j| / (v_j dt))        velocity limit (optional)
    q  <- clip(q + dq, lo, hi);  pan <- gaze(torso frame, x_d), rate-limited
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dposv, sposv

from torchrc.robot.native import NativeStep

__all__ = ["NumpyStep"]


def _posv(A, b):
    """LAPACK's SPD solve of one system A (6, 6), b (6,) in A's precision -> (c, x, info)."""
    return (dposv if A.dtype == np.float64 else sposv)(A, b)


def _np(t):
    return t.detach().cpu().numpy().copy()


class NumpyStep:
    """The controller's step on numpy arrays; built once per controller from its tasks.

    Parameters
    ----------
    ctrl : the :class:`~torchrc.robot.WholeBodyController` (its tasks and settings are read
        once, here; the route does not follow later changes of them).
    task_mask : (n,) tensor, 1 for the joints of the tool-tip task.
    winv : (n,) tensor, ``task_mask / weights``.
    """

    def __init__(self, ctrl, task_mask, winv) -> None:
        s = ctrl.settings
        self.tree = ctrl.robot.tree
        self.lam0_sq = ctrl.tool_tips.damping ** 2
        self.c_e = ctrl.tool_tips.error_damping
        self.eps = s.nullspace_eps
        self.mask, self.winv = _np(task_mask), _np(winv)
        self.q_def = _np(ctrl.posture.default_posture)
        lim = ctrl.limits
        self.lo, self.hi, self.gain = _np(lim.lower), _np(lim.upper), lim.gain
        self.lo_m, self.hi_m = self.lo + _np(lim.margin), self.hi - _np(lim.margin)
        self.step_limit = _np(ctrl.velocity.step_limit)
        g = ctrl.gaze_task
        self.gaze = None
        self.frames: tuple = ()
        if g is not None:
            self.gaze = (g.index, _np(g.offset), g.step_limit)
            self.frames = (g.parent,)
        self.eye6 = np.eye(6, dtype=self.mask.dtype)
        #: run the step in one C call (:class:`torchrc.robot.native.NativeStep`) when available;
        #: False: the numpy operations below
        self.compiled = True
        self.native = None
        route = self.tree.numpy_route(self.frames)
        if route.native is not None:
            gz = self.gaze
            self.native = NativeStep(
                route.native, arrays=dict(
                    mask=self.mask, winv=self.winv, q_def=self.q_def, lo=self.lo, hi=self.hi,
                    lo_m=self.lo_m, hi_m=self.hi_m, step_limit=self.step_limit,
                    gaze_offset=None if gz is None else gz[1]),
                scalars=dict(lam0_sq=self.lam0_sq, c_e=self.c_e, eps=self.eps, gain=self.gain,
                             gaze_step=0.0 if gz is None else gz[2]),
                gaze=-1 if gz is None else gz[0], gaze_node=route.N + 2 if gz else 0)

    @property
    def uses_kinematics(self) -> bool:
        """Whether a ``kin`` passed to the step is used (False on the compiled step, which
        evaluates its own kinematics in the same C call)."""
        return not (self.compiled and self.native is not None)

    def kinematics(self, q: np.ndarray, offsets: np.ndarray) -> tuple:
        """What the step needs of the forward kinematics at q (B, n): (tips (B, 2, 3),
        J (B, 6, n)[, the gaze parent's frame (1, B, 4, 4)])."""
        return self.tree.numpy_tips_and_jacobian(q, offsets, True, self.frames)

    @staticmethod
    def select(kin: tuple, keep: np.ndarray) -> tuple:
        """``kinematics`` of the rows ``keep`` (bool (B,)) only."""
        if keep.all():
            return kin
        return (kin[0][keep], kin[1][keep], *(w[:, keep] for w in kin[2:]))

    def __call__(self, q: np.ndarray, targets: np.ndarray, offsets: np.ndarray, alpha: float,
                 limit_speed: bool = True, kin: tuple | None = None):
        """q (B, n), targets, offsets (B, 2, 3) -> (q_new (B, n), |err| before (B,), dq (B, n)).
        ``kin``: ``kinematics(q, offsets)`` if the caller has it already (same result; the
        compiled step computes its own)."""
        if self.compiled and self.native is not None:
            out = self.native(q, targets, offsets, alpha, limit_speed)
            if out is not None:
                return out
        B = q.shape[0]
        e, J, *W = kin if kin is not None else self.kinematics(q, offsets)
        err = (targets - e).reshape(B, 6)
        err2 = (err * err).sum(-1)
        lam = self.lam0_sq + self.c_e * err2
        pen = np.maximum(self.lo_m - q, 0.0) - np.maximum(q - self.hi_m, 0.0)
        z = (alpha * self.mask) * ((self.q_def - q) + self.gain * pen)
        winv = self.winv
        locked = None
        for _ in range(2):  # a second pass only when a joint would leave its limits
            JW = J * winv[..., None, :]                                       # (B, 6, n)
            Mx = JW @ J.transpose(0, 2, 1)                                    # (B, 6, 6)
            y = self._solve(Mx, lam, err, (J @ z[..., None])[..., 0])         # (B, 6)
            dq = (JW.transpose(0, 2, 1) @ y[..., None])[..., 0] + z
            if locked is not None:
                dq = dq + locked
                break
            qn = q + dq
            out = (qn < self.lo) | (qn > self.hi)
            if not out.any():
                break
            locked = np.where(out, np.clip(qn, self.lo, self.hi) - q, 0.0)
            err = err - (J @ locked[..., None])[..., 0]
            keep = (~out).astype(q.dtype)
            winv = winv * keep
            z = z * keep
        if limit_speed:
            ratio = (np.abs(dq) / self.step_limit).max(-1, keepdims=True)
            dq = dq / np.maximum(ratio, 1.0)
        qn = np.minimum(np.maximum(q + dq, self.lo), self.hi)
        if self.gaze is not None:
            i, offset, step_limit = self.gaze
            T = W[0][0]                                                       # (B, 4, 4)
            R, p = T[:, :3, :3], T[:, :3, 3]
            m = 0.5 * (targets[:, 0] + targets[:, 1])                         # the midpoint
            v = (R.transpose(0, 2, 1) @ (m - (p + R @ offset))[..., None])[..., 0]
            dpan = np.arctan2(v[:, 1], v[:, 0]) - q[:, i]
            if limit_speed:
                dpan = np.minimum(np.maximum(dpan, -step_limit), step_limit)
            qn[:, i] = np.minimum(np.maximum(q[:, i] + dpan, self.lo[i]), self.hi[i])
        return qn, np.sqrt(err2), qn - q

    def _solve(self, Mx, lam, err, Jz):
        """(Mx + λ²I)⁻¹ err - (Mx + εI)⁻¹ Jz per sample: Mx (B, 6, 6) SPD, lam (B,), err and
        Jz (B, 6) -> (B, 6). LAPACK's Cholesky solve per system for small batches (no batched
        wrapper overhead), a batched ``numpy.linalg.solve`` for larger ones."""
        B = Mx.shape[0]
        if B <= 2:
            y = np.empty_like(err)
            for b in range(B):
                c0, y0, i0 = _posv(Mx[b] + lam[b] * self.eye6, err[b])
                c1, y1, i1 = _posv(Mx[b] + self.eps * self.eye6, Jz[b])
                if i0 or i1:      # not positive definite (degenerate): the general solver
                    break
                y[b] = y0 - y1
            else:
                return y
        A = np.stack([Mx + lam[:, None, None] * self.eye6, Mx + self.eps * self.eye6])
        sol = np.linalg.solve(A, np.stack([err, Jz])[..., None])[..., 0]
        return sol[0] - sol[1]
