"""The analytic whole-body controller that produces the ground truth (paper section IV).

The paper records its training data with "the analytic feedback controller based on the effector
Jacobian" of Gienger et al. (task-oriented whole-body motion). ``WholeBodyController`` is that
controller for a ``ToolKinematics`` robot: resolved-motion-rate control of both tool tips (a 6-D
task, eq. 1) with all joints, redundancy resolved in the null space.

Control law (one substep of length ``dt``; ``x_d`` the interpolated target, ``x = F^e(q, d)``)::

    err   = x_d - x                                         (6,)   both tool tips
    W     = diag(w)      joint weights (cost of moving a joint; big -> the joint moves little)
    M     = J W⁻¹ Jᵀ
    λ²    = λ₀² + c_e·|err|²                                Levenberg-Marquardt damping [Sugihara]
    dq_t  = W⁻¹ Jᵀ (M + λ² I)⁻¹ err                         damped, weighted pseudo-inverse step
    z     = α (q_def - q) + α κ·p(q)                        pull to the default posture + limits
    N z   = z - W⁻¹ Jᵀ (M + ε I)⁻¹ J z                      W-orthogonal null-space projection
    dq    = dq_t + N z

Defaults (``ControllerSettings``): λ₀ = 0.01 m, c_e = 1, ε = 1e-9, α = 10/s · dt = 0.2 per
substep (capped at 1/(1+κ) so the iteration cannot oscillate inside a limit margin), κ = 3,
margin 10 % of each joint's range. The feedback gain is K = 1/dt (a full, damped Gauss-Newton
step toward the target of each substep): targets come at ``rate_hz`` (5 Hz, as in the paper),
are linearly interpolated over ``substeps`` = 10 substeps (dt = 20 ms), and q is recorded at the
end of each sample period. The error-dependent damping keeps far (unreachable) targets from
producing wild steps; near the solution λ → λ₀ and the convergence is quadratic. The null-space
projector uses its own tiny ε, so the pull does not bias the task (the residual on reachable
targets is ~1e-6 m, set by the last substep's linearisation, not by the damping).

* **Joint limits.** ``p(q)`` is the signed penetration into a margin (``limit_margin`` of each
  joint's range) at both limits (positive near the lower limit), so ``α κ·p`` is a stiff, C¹
  joint-limit-avoidance term in the null space. Hard limits: a joint whose step would leave its range is moved exactly onto the
  limit and locked for that substep (its column is dropped and its motion is compensated by the
  others); finally q is clamped. Joints never leave their limits.
* **Joint speeds.** The step is scaled uniformly (direction kept) so that no joint exceeds
  ``speed_scale`` times its URDF velocity limit.
* **Redundancy resolution.** The fixed point of the law (err = 0, N z = 0) satisfies
  W (q - q_def) ∈ row(J) (plus the limit term): it is the posture that minimises the weighted
  distance ½ (q - q_def)ᵀ W (q - q_def) to the default posture among those that reach the
  targets. It does not depend on the history, so ``solve`` and ``track`` agree and the posture is
  a smooth function of targets and offsets (what a network has to learn).
* **Gaze.** The head pan is not task-relevant (zero Jacobian column) and is excluded from the
  task. It looks at the midpoint m of the two *targets*: with v = R_torsoᵀ (m - p_head) the
  midpoint in the torso frame, measured from the pan joint, ``pan = atan2(v_y, v_x)`` (clamped to
  its limits, rate-limited like every joint). It is a smooth function of targets and hip posture.

Joint weights and the default posture (by joint name) are in ``DEFAULT_WEIGHTS`` and
``DEFAULT_POSTURE``: the arms have weight 1, the hip rotations 4 and the hip height 40 per m²
(1 cm of hip height costs like 0.06 rad of arm motion), so the arms do most of the work and the
hip helps (e.g. the x-test offset at the circle centre leans the hip back by 0.19 rad and turns it
by 0.08 rad). The default posture has the elbows bent 73°, the upper arms 15° forward and 12°
out, the hip 2 cm below its nominal height, and puts both palm centres (default offset) on the
circle centres of the training pattern, so that the default posture *is* the solution there.

Everything runs in the robot's dtype/device (float64 by default), batched over leading
dimensions. Inputs with NaN/inf raise ``ValueError``.

[Sugihara] T. Sugihara, "Solvability-unconcerned inverse kinematics by the Levenberg-Marquardt
method", IEEE T-RO 27(5), 2011.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import pytorch_kinematics as pk
import torch

from torchrc.robot.kinematics import ToolKinematics

__all__ = [
    "DEFAULT_POSTURE",
    "DEFAULT_WEIGHTS",
    "ControllerSettings",
    "SolveResult",
    "WholeBodyController",
]

#: Default posture (radians / metres) by joint name; joints not listed default to 0 (clamped).
DEFAULT_POSTURE: dict[str, float] = {
    "hip_z": -0.02,
    "hip_yaw": 0.0, "hip_pitch": 0.0, "hip_roll": 0.0,
    "head_pan": 0.0,
    "l_shoulder_pitch": -0.27, "l_shoulder_roll": 0.21, "l_shoulder_yaw": 0.06,
    "l_elbow": -1.27, "l_wrist": 0.0,
    "r_shoulder_pitch": -0.27, "r_shoulder_roll": -0.21, "r_shoulder_yaw": -0.06,
    "r_elbow": -1.27, "r_wrist": 0.0,
}

#: Joint weights by joint name (the W of the weighted pseudo-inverse and posture cost); default 1.
DEFAULT_WEIGHTS: dict[str, float] = {
    "hip_z": 40.0,
    "hip_yaw": 4.0, "hip_pitch": 4.0, "hip_roll": 4.0,
}


@dataclass(frozen=True)
class ControllerSettings:
    """All numbers that define the controller's behaviour (hashed into the data cache key)."""

    rate_hz: float = 5.0          # target sample rate (paper: 5 Hz)
    substeps: int = 10            # integration substeps per sample (dt = 20 ms)
    damping: float = 0.01         # λ₀ (m): minimum damping of the pseudo-inverse
    error_damping: float = 1.0    # c_e: λ² grows with the squared task error (LM damping)
    nullspace_eps: float = 1e-9   # ε of the null-space projector
    nullspace_gain: float = 10.0  # α / dt (1/s): rate of the pull to the default posture
    limit_margin: float = 0.1     # joint-limit avoidance margin, fraction of each range
    limit_gain: float = 3.0       # κ: stiffness of the limit avoidance relative to the pull
    speed_scale: float = 1.0      # fraction of the URDF velocity limits allowed
    gaze_joint: str | None = "head_pan"
    default_posture: tuple = field(default_factory=tuple)  # (n,) in joint order
    weights: tuple = field(default_factory=tuple)          # (n,) in joint order

    def as_dict(self) -> dict:
        return asdict(self)


class SolveResult(NamedTuple):
    """What ``solve(..., full=True)`` returns."""

    q: torch.Tensor            # (..., n) joint angles
    residual: torch.Tensor     # (..., 2) tool-tip distance per hand (m)
    converged: torch.Tensor    # (...) bool: within tol and settled
    iterations: int            # iterations run (for the slowest target)


# ---------------------------------------------------------------------------------------------
class _TreeKinematics:
    """Forward kinematics of a URDF tree in one pass, and the Jacobians of both tool tips.

    Faster than one pytorch-kinematics pass per arm (the controller calls it every substep):
    only the frames on the way to the tips (and to ``extra_links``) are computed, level by level
    of the tree, so the two arms share each 4x4 matrix product. The geometric Jacobian column of
    joint j for tip h is a_j x (e_h - p_j) (revolute) or a_j (prismatic) when j is an ancestor of
    h, else 0. Static transforms, axes and joint types come from the pytorch-kinematics chain of
    the same URDF; the result agrees with ``ToolKinematics.tool_tips_and_jacobian`` to 1e-15.
    """

    def __init__(self, robot: ToolKinematics, extra_joints=(), urdf: bytes | None = None):
        data = robot.path.read_bytes() if urdf is None else urdf
        chain = pk.build_chain_from_urdf(data).to(dtype=robot.dtype, device=robot.device)
        names = robot.joint_names
        dt, dev = robot.dtype, robot.device
        self.dof = n = len(names)
        frames = []  # (name, parent index, depth, static 4x4, joint index, type, axis)

        def visit(frame, par, depth):
            m = torch.eye(4, dtype=dt, device=dev)
            if frame.link.offset is not None:
                m = m @ frame.link.offset.get_matrix()[0].to(dt)
            if frame.joint.offset is not None:
                m = m @ frame.joint.offset.get_matrix()[0].to(dt)
            jt = frame.joint.joint_type
            if jt in ("revolute", "continuous", "prismatic"):
                j, t = names.index(frame.joint.name), (2 if jt == "prismatic" else 1)
            else:
                j, t = -1, 0
            i = len(frames)
            frames.append((frame.name, par, depth, m, j, t,
                           torch.as_tensor(frame.joint.axis, dtype=dt, device=dev)))
            for ch in frame.children:
                visit(ch, i, depth + 1)

        visit(chain.find_frame(chain.get_frame_names(exclude_fixed=False)[0]), -1, 0)
        all_names = [f[0] for f in frames]
        # keep the frames on the way to the tips and to the parents of extra joints
        jframe = {names[f[4]]: i for i, f in enumerate(frames) if f[4] >= 0}
        for jn in extra_joints:
            if jn not in jframe:
                raise KeyError(f"joint '{jn}' not in {robot.path.name}; joints are {names}")
        starts = [all_names.index(t) for t in robot.tip_links]
        starts += [frames[jframe[jn]][1] for jn in extra_joints]
        keep = set()
        for i in starts:
            while i >= 0:
                keep.add(i)
                i = frames[i][1]
        order = sorted(keep, key=lambda i: (frames[i][2], i))       # level order
        pos = {i: k for k, i in enumerate(order)}
        self.frames = [all_names[i] for i in order]
        self.parent = [pos[frames[i][1]] if frames[i][1] >= 0 else -1 for i in order]
        depth = [frames[i][2] for i in order]
        S = torch.stack([frames[i][3] for i in order])
        self.S_R = S[:, :3, :3].contiguous()
        self.S_p = S[:, :3, 3].contiguous()
        jidx = [frames[i][4] for i in order]
        jtype = [frames[i][5] for i in order]
        self.axes = torch.stack([frames[i][6] for i in order])
        # joint -> its child-link frame (a joint not on the way to a tip gets frame 0: masked)
        self.joint_frame_idx = torch.tensor(
            [jidx.index(j) if j in jidx else 0 for j in range(n)], device=dev)
        self.tip_idx = [self.frames.index(t) for t in robot.tip_links]
        mask = torch.zeros(2, n, dtype=dt, device=dev)
        for h, ti in enumerate(self.tip_idx):
            i = ti
            while i >= 0:
                if jidx[i] >= 0:
                    mask[h, jidx[i]] = 1.0
                i = self.parent[i]
        self.tip_mask = mask
        self.revolute = torch.tensor([(jtype[jidx.index(j)] == 1) if j in jidx else True
                                      for j in range(n)], device=dev)
        self.joint_axes = self.axes[self.joint_frame_idx]
        self.index = {name: k for k, name in enumerate(self.frames)}
        #: joint name -> (position of its parent frame, static 4x4 of its frame) for extra joints
        self.joint_origin = {jn: (pos[frames[jframe[jn]][1]], frames[jframe[jn]][3])
                             for jn in extra_joints}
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
        # per-frame constants of the batched local transforms
        rev = torch.tensor([t == 1 for t in jtype], dtype=dt, device=dev)
        pris = torch.tensor([t == 2 for t in jtype], dtype=dt, device=dev)
        self._rev, self._pris = rev, pris
        self._qcol = torch.tensor([j if j >= 0 else n for j in jidx], device=dev)
        K = torch.stack([_skew(a) for a in self.axes]) * rev[:, None, None]
        self._SR_K = self.S_R @ K          # S_R·K and S_R·K² (rotation = S_R (I + sK + (1-c)K²))
        self._SR_KK = self.S_R @ K @ K
        self._SRa = (self.S_R @ self.axes.unsqueeze(-1)).squeeze(-1)   # prismatic direction
        basis = torch.zeros(len(order), 3, 4, 4, dtype=dt, device=dev)
        basis[:, 0, :3, :3] = self._SR_K
        basis[:, 1, :3, :3] = self._SR_KK
        basis[:, 2, :3, 3] = self._SRa * pris[:, None]
        self._basis = basis.view(len(order), 3, 16)
        self._prev = {lv[0]: (self.levels[i - 1][0], self.levels[i - 1][1])
                      for i, lv in enumerate(self.levels) if i > 0}
        tm = self.tip_mask[:, :, None, None]                                 # (2, n, 1, 1)
        isrev = self.revolute.to(dt)[None, :, None, None]
        self._rev_mask = tm * isrev
        self._pris_mask = tm * (1 - isrev)
        # selection (n, 3F): q -> [revolute angles, revolute angles, prismatic displacements]
        sel = torch.zeros(n, 3, len(order), dtype=dt, device=dev)
        for f, (j, t) in enumerate(zip(jidx, jtype)):
            if t == 1:
                sel[j, 0, f] = sel[j, 1, f] = 1.0
            elif t == 2:
                sel[j, 2, f] = 1.0
        self._sel = sel.view(n, 3 * len(order))
        self._buf = None
        T0 = torch.zeros(len(order), 4, 4, dtype=dt, device=dev)
        T0[:, :3, :3] = self.S_R
        T0[:, :3, 3] = self.S_p
        T0[:, 3, 3] = 1
        self._T0 = T0.view(len(order), 16)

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

    def frames_of(self, q: torch.Tensor) -> torch.Tensor:
        """q (B, n) -> world transforms (F, B, 4, 4) of the kept frames (level order).

        The result lives in a reused buffer: valid until the next call with the same batch size.
        """
        B = q.shape[0]
        F = self._T0.shape[0]
        T, out, ops = self._buffers(B, q)
        th = (q @ self._sel).T.reshape(3, F, B)              # revolute angle (twice), prismatic d
        sc = torch.stack([torch.sin(th[0]), 1 - torch.cos(th[1]), th[2]], -1)   # (F, B, 3)
        # local transforms T0 + sin·[S_R K] + (1-cos)·[S_R K²] + d·[S_R a] (homogeneous)
        torch.add(self._T0[:, None], torch.bmm(sc, self._basis), out=T.view(F, B, 16))
        out[0].copy_(T[0])
        for par, tmp, src, gather, Tl, dst in ops:
            if tmp is not None:
                torch.index_select(src, 0, gather, out=tmp)
            torch.bmm(par, Tl, out=dst)
        return out

    def tips_and_jacobian(self, q: torch.Tensor, d: torch.Tensor):
        """q (B, n), d (B, 2, 3) -> tips (B, 2, 3), J (B, 6, n), frames (F, B, 4, 4)."""
        B = q.shape[0]
        Tw = self.frames_of(q)
        Tt = Tw[self.tip_idx]                                     # (2, B, 4, 4)
        dh = torch.cat([d.transpose(0, 1), d.new_ones(2, B, 1)], -1)  # homogeneous (2, B, 4)
        e = torch.bmm(Tt.view(-1, 4, 4), dh.reshape(-1, 4, 1)).view(2, B, 4)[..., :3]
        Tj = Tw[self.joint_frame_idx]                             # (n, B, 4, 4)
        a = (Tj[..., :3, :3] * self.joint_axes[:, None, None, :]).sum(-1)     # (n, B, 3)
        lever = e.unsqueeze(1) - Tj[..., :3, 3]                   # (2, n, B, 3)
        col = torch.linalg.cross(a.unsqueeze(0), lever) * self._rev_mask \
            + a * self._pris_mask                                 # (2, n, B, 3)
        J = col.permute(2, 0, 3, 1).reshape(B, 6, self.dof)
        return e.transpose(0, 1), J, Tw


def _skew(a: torch.Tensor) -> torch.Tensor:
    z = a.new_zeros(())
    return torch.stack([torch.stack([z, -a[2], a[1]]), torch.stack([a[2], z, -a[0]]),
                        torch.stack([-a[1], a[0], z])])


def _check_finite(name, t):
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf")


# ---------------------------------------------------------------------------------------------
class WholeBodyController:
    """Jacobian-based whole-body controller of both tool tips (ground truth of the paper, sec. IV).

    Parameters
    ----------
    robot : the ``ToolKinematics`` to control.
    weights : joint weights, dict name -> w or a (n,) sequence; default ``DEFAULT_WEIGHTS``.
    default_posture : dict name -> value or (n,); default ``DEFAULT_POSTURE`` (clamped into the
        limits; unknown joints 0).
    **settings : any field of ``ControllerSettings`` (rate_hz, substeps, damping, ...).

    Main methods: ``track(targets, offsets)`` (follow a 5 Hz target sequence, record q per
    sample), ``solve(targets, offsets)`` (iterate to convergence on static targets).
    ``last_residual`` holds the per-hand tool-tip residual (m) of the last call.
    """

    def __init__(self, robot: ToolKinematics, *, weights=None, default_posture=None, **settings):
        self.robot = robot
        names = robot.joint_names
        dt, dev = robot.dtype, robot.device
        w = self._per_joint(weights, DEFAULT_WEIGHTS, 1.0, "weights")
        if (w <= 0).any() or not torch.isfinite(w).all():
            raise ValueError(f"weights must be finite and > 0, got {w.tolist()}")
        q_def = self._per_joint(default_posture, DEFAULT_POSTURE, 0.0, "default_posture")
        q_def = torch.clamp(q_def, robot.lower.cpu(), robot.upper.cpu())
        bad = set(settings) - set(ControllerSettings.__dataclass_fields__) - {"default_posture",
                                                                             "weights"}
        if bad:
            raise TypeError(f"unknown controller settings {sorted(bad)}; valid: "
                            f"{sorted(ControllerSettings.__dataclass_fields__)}")
        self.settings = ControllerSettings(**settings, default_posture=tuple(q_def.tolist()),
                                           weights=tuple(w.tolist()))
        s = self.settings
        if s.rate_hz <= 0 or s.substeps < 1:
            raise ValueError(f"rate_hz must be > 0 and substeps >= 1, got {s.rate_hz}, {s.substeps}")
        if not 0 <= s.limit_margin < 0.5:
            raise ValueError(f"limit_margin must be in [0, 0.5), got {s.limit_margin}")
        for name in ("damping", "error_damping", "nullspace_eps", "limit_gain"):
            if not getattr(s, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(s, name)}")
        for name in ("nullspace_gain", "speed_scale"):
            if not getattr(s, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(s, name)}")
        self.weights = w.to(dt).to(dev)
        self.default_posture = q_def.to(dt).to(dev)
        gaze = s.gaze_joint if (s.gaze_joint is not None and s.gaze_joint in names) else None
        #: the URDF as read when the controller was built (its kinematics; part of cache keys)
        self.urdf_bytes = robot.path.read_bytes()
        self._kin = _TreeKinematics(robot, extra_joints=(gaze,) if gaze else (),
                                    urdf=self.urdf_bytes)
        vlow, vhigh = self._kin_velocity_limits()
        self.max_speed = torch.minimum(vlow.abs(), vhigh.abs()).to(dt).to(dev) * s.speed_scale
        #: index of the gaze (head-pan) joint, or None when the robot has none
        self.gaze_index = names.index(gaze) if gaze else None
        if gaze:
            par, S = self._kin.joint_origin[gaze]
            self._gaze_parent, self._gaze_offset = par, S[:3, 3].clone()
            self._gaze_step_limit = float(self.max_speed[self.gaze_index]) * self.dt
        self._task_mask = (self._kin.tip_mask.sum(0) > 0).to(dt)   # joints that move a tip
        if self.gaze_index is not None:
            self._task_mask[self.gaze_index] = 0.0
        self._step_limit = self.max_speed * self.dt
        self._eye6 = torch.eye(6, dtype=dt, device=dev)
        self._winv = self._task_mask / self.weights
        rng = robot.upper - robot.lower
        self._margin = (s.limit_margin * rng).to(dt)
        self.last_residual: torch.Tensor | None = None

    # -------------------------------------------------------------------- helpers
    def _per_joint(self, value, defaults, fill, what) -> torch.Tensor:
        names = self.robot.joint_names
        if value is None:
            return torch.tensor([float(defaults.get(n, fill)) for n in names], dtype=torch.float64)
        if isinstance(value, dict):
            unknown = set(value) - set(names)
            if unknown:
                raise KeyError(f"{what}: unknown joints {sorted(unknown)}; joints are {names}")
            return torch.tensor([float(value.get(n, defaults.get(n, fill))) for n in names],
                                dtype=torch.float64)
        t = torch.as_tensor(value, dtype=torch.float64).cpu()
        if t.shape != (len(names),):
            raise ValueError(f"{what} must have shape ({len(names)},), got {tuple(t.shape)}")
        return t.clone()

    def _kin_velocity_limits(self):
        chain = pk.build_chain_from_urdf(self.urdf_bytes)
        lo, hi = chain.get_joint_velocity_limits()
        cn = chain.get_joint_parameter_names()
        idx = [cn.index(n) for n in self.robot.joint_names]
        lo = torch.tensor([lo[i] for i in idx], dtype=torch.float64)
        hi = torch.tensor([hi[i] for i in idx], dtype=torch.float64)
        # a joint without a velocity limit (0 in the URDF) gets 2 rad/s (or m/s)
        lo = torch.where(lo == 0, torch.full_like(lo, 2.0), lo)
        hi = torch.where(hi == 0, torch.full_like(hi, 2.0), hi)
        return lo, hi

    def _check_alpha(self, alpha: float) -> None:
        # per joint the null-space iteration is q <- q + α(1+κ)(q* - q) inside a limit margin:
        # stable and non-oscillating only for α(1+κ) <= 1
        k = self.settings.limit_gain
        if not 0 < alpha * (1 + k) <= 1 + 1e-12:
            raise ValueError(
                f"null-space step α = {alpha:g} per substep with limit_gain κ = {k:g} must satisfy "
                f"0 < α(1+κ) <= 1 (lower nullspace_gain or limit_gain, or raise substeps)")

    @property
    def nullspace_step(self) -> float:
        """α per substep of ``track``: nullspace_gain·dt, capped at 1/(1+κ) (see _check_alpha)."""
        return min(self.settings.nullspace_gain * self.dt, 1.0 / (1.0 + self.settings.limit_gain))

    @property
    def dt(self) -> float:
        """Substep length in seconds."""
        return 1.0 / (self.settings.rate_hz * self.settings.substeps)

    def __repr__(self) -> str:
        s = self.settings
        return (f"WholeBodyController(robot={self.robot.name!r}, rate_hz={s.rate_hz}, "
                f"substeps={s.substeps}, damping={s.damping}, nullspace_gain={s.nullspace_gain})")

    def _as(self, x, name) -> torch.Tensor:
        if not isinstance(x, torch.Tensor):
            try:
                x = torch.as_tensor(x, dtype=self.robot.dtype)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{name} must be a float tensor or array: {exc}") from exc
        if not (x.is_floating_point() or x.dtype in (torch.int32, torch.int64)):
            raise ValueError(f"{name} must be a float tensor, got dtype {x.dtype}")
        x = x.to(dtype=self.robot.dtype, device=self.robot.device)
        _check_finite(name, x)
        return x

    def _q0(self, q0, B) -> torch.Tensor:
        n = self.robot.dof
        if q0 is None:
            return self.default_posture.expand(B, n).clone()
        q0 = self._as(q0, "q0")
        if q0.shape[-1] != n:
            raise ValueError(f"q0 must have shape ({n},) or (B, {n}), got {tuple(q0.shape)}")
        q0 = q0.reshape(-1, n)
        if q0.shape[0] == 1:
            q0 = q0.expand(B, n)
        if q0.shape[0] != B:
            raise ValueError(f"q0 has {q0.shape[0]} rows, expected 1 or {B}")
        return self.robot.clamp(q0).clone()

    def gaze(self, R_torso: torch.Tensor, p_head: torch.Tensor, targets: torch.Tensor):
        """Head-pan angle (B,) looking at the midpoint of the two targets (B, 2, 3).

        ``R_torso`` (B, 3, 3) and ``p_head`` (B, 3): orientation of the pan joint's parent frame
        and the pan joint's origin, world frame. pan = atan2(v_y, v_x), v = R_torsoᵀ (m - p_head).
        """
        m = targets.mean(-2)
        v = (R_torso.transpose(-1, -2) @ (m - p_head).unsqueeze(-1)).squeeze(-1)
        return torch.atan2(v[..., 1], v[..., 0])

    # -------------------------------------------------------------------- one substep
    def _step(self, q, x_d, d, alpha, limit_speed=True):
        """One control substep (module docstring). q (B, n), x_d (B, 2, 3), d (B, 2, 3) ->
        new q (B, n), |err| before the step (B,), the step dq (B, n)."""
        s = self.settings
        B = q.shape[0]
        lo, hi = self.robot.lower, self.robot.upper
        e, J, Tw = self._kin.tips_and_jacobian(q, d)
        err = (x_d - e).reshape(B, 6)
        err2 = (err * err).sum(-1)
        # diagonal shifts: λ² (LM-damped task) and ε (null-space projector)
        shift = torch.stack([s.damping ** 2 + s.error_damping * err2,
                             err2.new_full((B,), s.nullspace_eps)])           # (2, B)
        # null-space objective: pull to the default posture + joint-limit avoidance (W⁻¹∇H)
        m = self._margin
        pen = torch.clamp(lo + m - q, min=0) - torch.clamp(q - (hi - m), min=0)
        z = (alpha * self._task_mask) * ((self.default_posture - q) + s.limit_gain * pen)
        winv = self._winv
        locked = None
        for _ in range(2):  # a second pass only when a joint would leave its limits
            JW = J * winv.unsqueeze(-2)                                          # (B, 6, n)
            Mx = JW @ J.transpose(1, 2)                                          # (B, 6, 6)
            A = Mx.unsqueeze(0) + shift[..., None, None] * self._eye6           # (2, B, 6, 6)
            rhs = torch.stack([err, (J @ z.unsqueeze(-1)).squeeze(-1)]).unsqueeze(-1)
            y = torch.linalg.solve_ex(A, rhs)[0]            # (2, B, 6, 1); A is SPD + shift
            dq = (JW.transpose(1, 2) @ (y[0] - y[1])).squeeze(-1) + z
            if locked is not None:
                dq = dq + locked
                break
            qn = q + dq
            out = (qn < lo) | (qn > hi)
            if not out.any():
                break
            # lock those joints onto their limits; the others compensate their motion
            locked = torch.where(out, torch.clamp(qn, lo, hi) - q, torch.zeros_like(q))
            err = err - (J @ locked.unsqueeze(-1)).squeeze(-1)
            keep = (~out).to(q.dtype)
            winv = winv * keep
            z = z * keep
        if limit_speed:
            ratio = (dq.abs() / self._step_limit).amax(-1, keepdim=True)
            dq = dq / torch.clamp(ratio, min=1.0)
        qn = torch.clamp(q + dq, lo, hi)
        if self.gaze_index is not None:
            g, par = self.gaze_index, self._gaze_parent
            Rp, pp = Tw[par, :, :3, :3], Tw[par, :, :3, 3]
            pan = self.gaze(Rp, pp + Rp @ self._gaze_offset, x_d)
            dpan = pan - q[:, g]
            if limit_speed:
                lim = self._gaze_step_limit
                dpan = torch.clamp(dpan, -lim, lim)
            qn[:, g] = torch.clamp(q[:, g] + dpan, lo[g], hi[g])
        return qn, err2.sqrt(), qn - q

    def _residual(self, q, targets, d):
        """Per-hand tool-tip distance (..., 2)."""
        e = self.robot.tool_tips(q, d)
        return torch.linalg.vector_norm(e - targets, dim=-1)

    # -------------------------------------------------------------------- public API
    def _prepare_sequence(self, targets, offsets):
        x = self._as(targets, "targets")
        if x.ndim not in (3, 4) or x.shape[-2:] != (2, 3):
            raise ValueError(f"targets must have shape (T, 2, 3) or (B, T, 2, 3), got {tuple(x.shape)}")
        batched = x.ndim == 4
        if not batched:
            x = x.unsqueeze(0)
        B, T = x.shape[:2]
        if T == 0:
            raise ValueError("targets is empty: need at least one sample (T >= 1)")
        d = self._as(offsets, "offsets")
        if d.shape == (2, 3):
            d = d.expand(B, T, 2, 3)
        elif batched and d.shape == (B, 2, 3):
            d = d.unsqueeze(1).expand(B, T, 2, 3)
        elif not batched and d.shape == (T, 2, 3):
            d = d.unsqueeze(0)
        elif batched and d.shape == (B, T, 2, 3):
            pass
        else:
            want = "(2, 3), (B, 2, 3) or (B, T, 2, 3)" if batched else "(2, 3) or (T, 2, 3)"
            raise ValueError(f"offsets must have shape {want} for targets {tuple(x.shape)}, "
                             f"got {tuple(d.shape)}")
        return x, d.contiguous(), batched

    @torch.no_grad()
    def track(self, targets, offsets, q0=None, *, return_residual: bool = False):
        """Follow a target sequence given at ``rate_hz`` and record q at each sample.

        targets (T, 2, 3) or (B, T, 2, 3) [left, right] tool-tip targets (m, world);
        offsets (2, 3), (T, 2, 3) [unbatched] or (B, 2, 3), (B, T, 2, 3) [batched];
        q0 (n,) or (B, n) start posture (default: the default posture).
        -> q (T, n) or (B, T, n); with ``return_residual`` also the per-hand tool-tip residual
        (T, 2) / (B, T, 2) in metres at the recorded samples (also in ``last_residual``).

        Between samples the target moves linearly over ``substeps`` substeps from the previous
        target (for the first sample: from the start posture's tool tips). The first samples
        include the approach from q0 (speed-limited); everything after that is within tolerance
        on reachable targets.
        """
        x, d, batched = self._prepare_sequence(targets, offsets)
        B, T = x.shape[:2]
        q = self._q0(q0, B)
        N = self.settings.substeps
        alpha = self.nullspace_step
        prev = self.robot.tool_tips(q, d[:, 0])
        out = torch.empty(B, T, self.robot.dof, dtype=q.dtype, device=q.device)
        for t in range(T):
            xt, dt_ = x[:, t], d[:, t]
            for k in range(1, N + 1):
                xd = prev + (xt - prev) * (k / N)
                q, _, _ = self._step(q, xd, dt_, alpha)
            out[:, t] = q
            prev = xt
        res = self._residual(out, x, d)
        self.last_residual = res if batched else res[0]
        q_out = out if batched else out[0]
        return (q_out, self.last_residual) if return_residual else q_out

    @torch.no_grad()
    def solve(self, targets, offsets, q0=None, *, tol: float = 1e-4, step_tol: float = 1e-5,
              max_iter: int = 400, alpha: float | None = None, return_residual: bool = False,
              full: bool = False):
        """Iterate the control law on static targets until converged (iterative IK).

        targets (..., 2, 3); offsets (2, 3) or broadcastable (..., 2, 3); q0 (n,) or (..., n)
        (default: the default posture) -> q (..., n). Converged when every tool tip is within
        ``tol`` (m) of its target and the largest joint step is below ``step_tol`` (the posture
        has settled in the null space); a target out of reach stops when the posture is stationary
        (best effort, large residual). ``return_residual`` adds the per-hand residual (..., 2);
        ``full`` returns a ``SolveResult(q, residual, converged (...), iterations)``.
        Each iteration is one control substep on the fixed targets: joint-speed limits act as a
        trust region (``dt`` per iteration) and the null-space step is ``alpha`` (default
        1/(1+κ) = 0.25, the largest that cannot oscillate inside a limit margin). The fixed point
        is the same as ``track``'s, so both give the same posture for the same target and offset.
        Typically 25-45 iterations; converged targets leave the batch early.
        """
        x = self._as(targets, "targets")
        if x.ndim < 2 or x.shape[-2:] != (2, 3):
            raise ValueError(f"targets must have shape (..., 2, 3), got {tuple(x.shape)}")
        d = self._as(offsets, "offsets")
        if d.ndim < 2 or d.shape[-2:] != (2, 3):
            raise ValueError(f"offsets must have shape (..., 2, 3), got {tuple(d.shape)}")
        if tol <= 0 or max_iter < 1:
            raise ValueError(f"tol must be > 0 and max_iter >= 1, got {tol}, {max_iter}")
        if alpha is None:
            alpha = 1.0 / (1.0 + self.settings.limit_gain)
        self._check_alpha(alpha)
        n = self.robot.dof
        try:
            batch = torch.broadcast_shapes(x.shape[:-2], d.shape[:-2])
        except RuntimeError as exc:
            raise ValueError(f"batch shapes of targets {tuple(x.shape[:-2])} and offsets "
                             f"{tuple(d.shape[:-2])} do not broadcast") from exc
        xb = x.expand(*batch, 2, 3).reshape(-1, 2, 3)
        db = d.expand(*batch, 2, 3).reshape(-1, 2, 3)
        B = xb.shape[0]
        if q0 is None:
            q = self.default_posture.expand(B, n).clone()
        else:
            q0 = self._as(q0, "q0")
            if q0.shape[-1] != n:
                raise ValueError(f"q0 must have shape (..., {n}), got {tuple(q0.shape)}")
            q = self.robot.clamp(q0.expand(*batch, n).reshape(B, n)).clone()
        active = torch.arange(B, device=q.device)
        converged = torch.zeros(B, dtype=torch.bool, device=q.device)
        iters = 0
        check = 5
        prev_err = None
        for it in range(max_iter):
            qa, xa, da = q[active], xb[active], db[active]
            qa, _, dq = self._step(qa, xa, da, alpha)
            q[active] = qa
            iters = it + 1
            if iters % check == 0 or iters == max_iter:
                step = dq.abs().amax(-1)
                res = self._residual(qa, xa, da).amax(-1)
                ok = (res < tol) & (step < step_tol)
                stuck = step < step_tol * 0.1  # stationary but not within tol: best effort
                if prev_err is not None:
                    stuck = stuck & (res >= prev_err[: res.shape[0]] - 1e-9)
                converged[active[ok]] = True
                done = ok | stuck
                prev_err = res[~done]
                active = active[~done]
                if active.numel() == 0:
                    break
        res = self._residual(q, xb, db)
        q_out = q.reshape(*batch, n)
        res = res.reshape(*batch, 2)
        self.last_residual = res
        if full:
            return SolveResult(q_out, res, converged.reshape(batch), iters)
        return (q_out, res) if return_residual else q_out
