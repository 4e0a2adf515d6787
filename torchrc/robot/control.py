"""The analytic whole-body controller that produces the ground truth (paper section IV).

The paper records its training data with "the analytic feedback controller based on the effector
Jacobian" of Gienger et al. (task-oriented whole-body motion). ``WholeBodyController`` is that
controller for a ``ToolKinematics`` robot: resolved-motion-rate control of both tool tips (a 6-D
task, eq. 1) with all joints, redundancy resolved in the null space. It composes the tasks of
``torchrc.robot.tasks`` (one per file, each with its equation) in one damped least-squares step,
``WholeBodyController.step``::

    err, λ²  = tool-tip task                                   (6,) per sample
    z        = α (q_def - q) + α κ·p(q)                        posture + joint-limit avoidance
    dq       = W⁻¹Jᵀ (JW⁻¹Jᵀ + λ² I)⁻¹ err + z - W⁻¹Jᵀ (JW⁻¹Jᵀ + ε I)⁻¹ J z
    dq       <- joints leaving their limits locked onto them, step scaled to the velocity limits
    q        <- clamp(q + dq);  head pan <- gaze

Defaults (``ControllerSettings``): λ₀ = 0.01 m, c_e = 1, ε = 1e-9, α = 10/s · dt = 0.2 per
substep (capped at 1/(1+κ) so the iteration cannot oscillate inside a limit margin), κ = 3,
margin 10 % of each joint's range. Targets come at ``rate_hz`` (5 Hz, as in the paper), are
linearly interpolated over ``substeps`` = 10 substeps (dt = 20 ms), and q is recorded at the end
of each sample period. The null-space projector uses its own tiny ε, so the pull does not bias
the task.

Joint weights and the default posture (by joint name) are in ``DEFAULT_WEIGHTS`` and
``DEFAULT_POSTURE``: the arms have weight 1, the hip rotations 4 and the hip height 40 per m²
(1 cm of hip height costs like 0.06 rad of arm motion), so the arms do most of the work and the
hip helps. The default posture has the elbows bent 73°, the upper arms 15° forward and 12°
out, the hip 2 cm below its nominal height, and puts both palm centres (default offset) on the
circle centres of the training pattern, so that the default posture *is* the solution there.
Measured behaviour (residuals, iteration counts): ``docs/controller.md``.

Everything runs in the robot's dtype/device (float64 by default), batched over leading
dimensions. Inputs with NaN/inf raise ``ValueError``.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import torch

from torchrc.robot.inputs import per_joint, prepare_sequence, robot_tensor
from torchrc.robot.kinematics import FAST_BATCH, ToolKinematics
from torchrc.robot.native_step import NativeStep
from torchrc.robot.settings import DEFAULT_POSTURE, DEFAULT_WEIGHTS, ControllerSettings
from torchrc.robot.tasks import GazeTask, JointLimits, PostureTask, ToolTipTask, VelocityLimit
from torchrc.robot.tasks.base import CountsEdits
from torchrc.types import TensorLike

__all__ = [
    "DEFAULT_POSTURE",
    "DEFAULT_WEIGHTS",
    "ControllerSettings",
    "SolveResult",
    "Step",
    "WholeBodyController",
]


class SolveResult(NamedTuple):
    """What ``solve(..., full=True)`` returns.

    Attributes
    ----------
    q : torch.Tensor, shape (..., n)
        Joint angles.
    residual : torch.Tensor, shape (..., 2)
        Tool-tip distance per hand (m).
    converged : torch.Tensor, shape (...)
        Within ``tol`` and settled (bool).
    iterations : int
        Iterations run (for the slowest target).
    """

    q: torch.Tensor            # (..., n) joint angles
    residual: torch.Tensor     # (..., 2) tool-tip distance per hand (m)
    converged: torch.Tensor    # (...) bool: within tol and settled
    iterations: int            # iterations run (for the slowest target)


class Step(NamedTuple):
    """What ``WholeBodyController.step`` returns.

    Attributes
    ----------
    q : torch.Tensor, shape (B, n)
        Joint angles after the step.
    error : torch.Tensor, shape (B,)
        ``|err|`` of both tool tips before the step (m).
    dq : torch.Tensor, shape (B, n)
        The step taken (after limits).
    """

    q: torch.Tensor            # (B, n) joint angles after the step
    error: torch.Tensor        # (B,) |err| of both tool tips BEFORE the step (m)
    dq: torch.Tensor           # (B, n) the step taken (after limits)


class WholeBodyController(CountsEdits):
    """Jacobian-based whole-body controller of both tool tips (ground truth of the paper, sec. IV).

    Parameters
    ----------
    robot : ToolKinematics
        The robot to control.
    weights : mapping of str to float, or sequence of float, optional
        Joint weights, name -> w or one per joint (n,); default the robot description's
        (``robot.controller_defaults``), else ``DEFAULT_WEIGHTS``.
    default_posture : mapping of str to float, or sequence of float, optional
        Name -> value or (n,); default the robot description's, else ``DEFAULT_POSTURE``
        (clamped into the limits; unknown joints 0).
    backend : {"torch", "native", "auto"}, default "torch"
        ``"torch"``: the reference (the ground truth of the paper runs); ``"native"``: the same
        step compiled by numba (``torchrc.robot.native_step``) for CPU tensors without
        gradients (``"numpy"`` is its former name); ``"auto"``: native for CPU batches of at most
        ``FAST_BATCH``, torch otherwise.
    **settings
        Any field of ``ControllerSettings`` (``rate_hz``, ``substeps``, ``damping``, ...).

    Attributes
    ----------
    last_residual : torch.Tensor or None
        The per-hand tool-tip residual (m) of the last ``track`` / ``solve``.

    Notes
    -----
    Main methods: ``track`` (follow a 5 Hz target sequence, record q per sample),
    ``solve`` (iterate to convergence on static targets), ``step`` (one damped
    least-squares step; what both iterate). The tasks: ``tool_tips``, ``posture``, ``limits``,
    ``velocity``, ``gaze_task`` (None without a gaze joint).
    """

    def __init__(self, robot: ToolKinematics, *,
                 weights: Mapping[str, float] | Sequence[float] | None = None,
                 default_posture: Mapping[str, float] | Sequence[float] | None = None,
                 backend: str = "torch", **settings: Any) -> None:  # fmt: skip
        if backend not in ("torch", "native", "numpy", "auto"):
            raise ValueError(f"backend must be 'torch', 'native' or 'auto', got {backend!r}")
        backend = "native" if backend == "numpy" else backend
        self.robot = robot
        self.backend = backend
        names = robot.joint_names
        dt, dev = robot.dtype, robot.device
        own = getattr(robot, "controller_defaults", None) or {}   # a robot description's
        settings = {**own.get("settings", {}), **settings}
        w = per_joint(names, weights, own.get("weights", DEFAULT_WEIGHTS), 1.0, "weights")
        if (w <= 0).any() or not torch.isfinite(w).all():
            raise ValueError(f"weights must be finite and > 0, got {w.tolist()}")
        q_def = per_joint(names, default_posture, own.get("default_posture", DEFAULT_POSTURE),
                          0.0, "default_posture")
        q_def = torch.clamp(q_def, robot.lower.cpu(), robot.upper.cpu())
        bad = set(settings) - set(ControllerSettings.__dataclass_fields__) - {"default_posture",
                                                                             "weights"}
        if bad:
            raise TypeError(f"unknown controller settings {sorted(bad)}; valid: "
                            f"{sorted(ControllerSettings.__dataclass_fields__)}")
        self.settings = ControllerSettings(**settings, default_posture=tuple(q_def.tolist()),
                                           weights=tuple(w.tolist()))
        s = self.settings
        s.validate()
        self.weights = w.to(dt).to(dev)
        self.default_posture = q_def.to(dt).to(dev)
        tree = robot.tree
        self.max_speed = robot.velocity_limit * s.speed_scale
        self.tool_tips = ToolTipTask(s.damping, s.error_damping)
        self.posture = PostureTask(self.default_posture)
        self.limits = JointLimits(robot.lower, robot.upper, s.limit_margin, s.limit_gain)
        self.velocity = VelocityLimit(self.max_speed, self.dt)
        gaze = s.gaze_joint if (s.gaze_joint is not None and s.gaze_joint in names) else None
        #: index of the gaze (head-pan) joint, or None when the robot has none
        self.gaze_index = names.index(gaze) if gaze else None
        self.gaze_task = None
        if gaze:
            par, S = tree.joint_origin(gaze)
            self.gaze_task = GazeTask(gaze, self.gaze_index, par, S[:3, 3].clone(),
                                      float(self.max_speed[self.gaze_index]) * self.dt)
        #: (n,) 1 for the joints of the tool-tip task (those that move a tip, not the gaze)
        self.task_mask = (tree.tip_mask.sum(0) > 0).to(dt)
        if self.gaze_index is not None:
            self.task_mask[self.gaze_index] = 0.0
        self._eye6 = torch.eye(6, dtype=dt, device=dev)
        #: (n,) W⁻¹ of the tool-tip task: task_mask / weights
        self.inverse_weights = self.task_mask / self.weights
        #: the native route of ``step`` (``NativeStep``; None for backend "torch" or off the CPU)
        self.native = NativeStep(self) if backend != "torch" and robot.device.type == "cpu" \
            else None
        # the fast lane of ``step`` (float64 robots with a native route): batches up to this
        self._lane = self.native is not None and dt is torch.float64
        self._lane_batch = sys.maxsize if backend == "native" else FAST_BATCH
        self._alpha: tuple = (None, 0.0)
        self.last_residual: torch.Tensor | None = None

    # -------------------------------------------------------------------- helpers
    @property
    def urdf_bytes(self) -> bytes:
        """The robot's URDF as read (its kinematics; part of the data cache keys)."""
        return self.robot.urdf_bytes

    @property
    def nullspace_step(self) -> float:
        """α per substep of ``track``: nullspace_gain·dt, capped at 1/(1+κ) (see PostureTask)."""
        s = self.settings
        alpha = min(s.nullspace_gain * self.dt, 1.0 / (1.0 + s.limit_gain))
        self._alpha = (s, alpha)    # the (frozen) settings it was computed from
        return alpha

    @property
    def dt(self) -> float:
        """Substep length in seconds."""
        return 1.0 / (self.settings.rate_hz * self.settings.substeps)

    def __repr__(self) -> str:
        s = self.settings
        b = "" if self.backend == "torch" else f", backend={self.backend!r}"
        return (f"WholeBodyController(robot={self.robot.name!r}, rate_hz={s.rate_hz}, "
                f"substeps={s.substeps}, damping={s.damping}, nullspace_gain={s.nullspace_gain}"
                f"{b})")

    def _as(self, x, name) -> torch.Tensor:
        return robot_tensor(self.robot, x, name)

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

    def gaze(self, R_torso: torch.Tensor, p_head: torch.Tensor,
             targets: torch.Tensor) -> torch.Tensor:  # fmt: skip
        """Head-pan angle looking at the midpoint ``m`` of the two targets (``GazeTask.angle``).

        ``pan = atan2(v_y, v_x)`` with ``v = R_torsoᵀ (m − p_head)``.

        Parameters
        ----------
        R_torso : torch.Tensor, shape (B, 3, 3)
            The torso's rotation.
        p_head : torch.Tensor, shape (B, 3)
            The head's position.
        targets : torch.Tensor, shape (B, 2, 3)
            The tool-tip targets.

        Returns
        -------
        torch.Tensor, shape (B,)
            The pan angle (rad).
        """
        return GazeTask.angle(R_torso, p_head, targets)

    # -------------------------------------------------------------------- one step
    def step(self, q: torch.Tensor, targets: torch.Tensor, offsets: torch.Tensor,
             alpha: float | None = None, *, limit_speed: bool = True,
             out: Step | Sequence[torch.Tensor] | None = None) -> Step:
        """One damped least-squares step of both tool tips (module docstring).

        With the null-space posture, joint-limit avoidance, position and velocity limits and the
        gaze. Iterating it on fixed targets is ``solve``; on interpolated targets,
        ``track``. A refinement loop (e.g. after a learned first guess) calls it on the fixed
        targets with ``alpha = 1/(1+κ)`` as ``solve`` does and stops when ``error`` (the residual
        before the step; ``robot.tool_tips`` gives the one after) is below its tolerance.

        Parameters
        ----------
        q : torch.Tensor, shape (B, n)
            Joint angles, in the robot's dtype and device.
        targets : torch.Tensor, shape (B, 2, 3)
            Tool-tip targets [left, right] (m, world).
        offsets : torch.Tensor, shape (B, 2, 3)
            Tool offsets. All three finite: the native route checks them inside its kernel
            (``ValueError`` naming the input); the torch route does not (this is the inner
            loop of ``track`` and ``solve``, whose inputs are checked once).
        alpha : float, optional
            The null-space step (default ``nullspace_step``; ``solve`` uses 1/(1+κ)).
        limit_speed : bool, default True
            False skips the velocity limit (the position limits always hold).
        out : Step or sequence of three torch.Tensor, optional
            Tensors to write the result into, as torch's ``out=``: ``q`` (B, n), ``error``
            (B,), ``dq`` (B, n), each of the result's dtype and device and exactly its shape;
            not overlapping each other. ``out.q`` may be ``q`` itself: the step in place
            (``ctrl.step(q, x, d, out=s)`` with ``q = s.q``, a control loop that allocates
            nothing).

        Returns
        -------
        Step
            ``q`` (B, n) after the step, ``error`` (B,) ``|x_d − x|`` before it, ``dq`` (B, n);
            with ``out``, those tensors (``out`` itself when it is a ``Step``).

        Raises
        ------
        ValueError
            Wrong shapes; on the native route also NaN/inf in q, targets or offsets; ``out``
            tensors of another shape, dtype or device, or overlapping each other.
        TypeError
            ``out`` not three tensors.

        Notes
        -----
        Float64 CPU tensors (C-contiguous, no gradient) of a float64 robot with a native route
        take a fast lane: their memory goes straight into the compiled step (no copies, no
        torch operations). The three outputs are new tensors on one of a few kept buffers that
        nothing references any more (a result kept in any form, a view, a numpy array, its
        storage or an autograd graph, keeps its buffer to itself; batches up to 8), else
        allocated; with ``out`` (float64 CPU C-contiguous tensors as well) they are written in
        place. A loop of steps that feeds ``q`` back is cheaper still through
        ``torchrc.robot.ControlLoop`` (its state and outputs checked once, not per step).
        """
        if alpha is None:
            alpha = self._alpha[1] if self._alpha[0] is self.settings else self.nullspace_step
        if self._lane:    # float64 CPU tensors: straight into the kernel (checks NaN/inf)
            r = self.native.step_tensors(q, targets, offsets, alpha, limit_speed,
                                         self._lane_batch, out)
            if r is not None:
                return _STEP(Step, r) if out is None or type(out) is not Step else out
        s = self._step(q, targets, offsets, alpha, limit_speed)
        return s if out is None else _into(out, s)

    def _step(self, q, targets, offsets, alpha, limit_speed) -> Step:
        """``step`` off the fast lane: the general native route or the torch route."""
        n = self.robot.dof
        if q.ndim != 2 or q.shape[1] != n or targets.shape != (q.shape[0], 2, 3) \
                or offsets.shape != targets.shape:
            raise ValueError(f"step needs q (B, {n}), targets and offsets (B, 2, 3); got "
                             f"{tuple(q.shape)}, {tuple(targets.shape)}, {tuple(offsets.shape)}")
        if self.uses_native(q, targets, offsets):
            out = self.native(*(t.detach().resolve_neg().numpy() for t in (q, targets, offsets)),
                              alpha, limit_speed)
            if q.dtype is torch.float64:
                return Step(*map(torch.from_numpy, out))
            return Step(*(torch.from_numpy(a).to(q.dtype) for a in out))
        s, lim = self.settings, self.limits
        B = q.shape[0]
        e, J, Tw = self.robot.tree.tips_and_jacobian(q, offsets)
        err = self.tool_tips.error(e, targets)
        err2 = (err * err).sum(-1)
        # diagonal shifts: λ² (LM-damped task) and ε (null-space projector)
        shift = torch.stack([self.tool_tips.damping_sq(err2),
                             err2.new_full((B,), s.nullspace_eps)])           # (2, B)
        # null-space objective: pull to the default posture + joint-limit avoidance (W⁻¹∇H)
        z = (alpha * self.task_mask) * (self.posture.pull(q) + lim.gain * lim.penetration(q))
        winv = self.inverse_weights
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
            out = lim.outside(qn)
            if not out.any():
                break
            # lock those joints onto their limits; the others compensate their motion
            locked = lim.lock(q, qn, out)
            err = err - (J @ locked.unsqueeze(-1)).squeeze(-1)
            keep = (~out).to(q.dtype)
            winv = winv * keep
            z = z * keep
        if limit_speed:
            dq = self.velocity.scale(dq)
        qn = lim.clamp(q + dq)
        g = self.gaze_task
        if g is not None:
            dpan = g.pan(Tw, targets) - q[:, g.index]
            if limit_speed:
                dpan = torch.clamp(dpan, -g.step_limit, g.step_limit)
            qn[:, g.index] = torch.clamp(q[:, g.index] + dpan, lim.lower[g.index],
                                         lim.upper[g.index])
        return Step(qn, err2.sqrt(), qn - q)

    def uses_native(self, q: torch.Tensor, targets: torch.Tensor, offsets: torch.Tensor) -> bool:
        """Whether ``step`` takes the native route for these tensors.

        Parameters
        ----------
        q, targets, offsets : torch.Tensor
            The arguments of ``step``.

        Returns
        -------
        bool
            True for backend "native", or "auto" with batch <= ``FAST_BATCH``, on CPU tensors in
            the robot's dtype that need no gradient.
        """
        if self.native is None:
            return False
        dt = self.robot.dtype
        return (q.dtype is dt and targets.dtype is dt and offsets.dtype is dt
                and q.is_cpu and targets.is_cpu and offsets.is_cpu
                and not (torch.is_grad_enabled() and (q.requires_grad or targets.requires_grad
                                                      or offsets.requires_grad))
                and (self.backend == "native" or q.shape[0] <= FAST_BATCH))

    def _residual(self, q, targets, d):
        """Per-hand tool-tip distance (..., 2)."""
        e = self.robot.tool_tips(q, d)
        return torch.linalg.vector_norm(e - targets, dim=-1)

    # -------------------------------------------------------------------- public API
    def prepare_sequence(self, targets: TensorLike,
                         offsets: TensorLike) -> tuple[torch.Tensor, torch.Tensor, bool]:  # fmt: skip
        """Validate a target sequence and its offsets (``torchrc.robot.inputs.prepare_sequence``).

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3) or (B, T, 2, 3)
            Tool-tip targets.
        offsets : TensorLike
            As ``track`` accepts them.

        Returns
        -------
        tuple of (torch.Tensor, torch.Tensor, bool)
            Targets (B, T, 2, 3), contiguous offsets (B, T, 2, 3), and whether the input was
            batched.
        """
        return prepare_sequence(self.robot, targets, offsets)

    @torch.no_grad()
    def track(self, targets: TensorLike, offsets: TensorLike, q0: TensorLike | None = None, *,
              return_residual: bool = False) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Follow a target sequence given at ``rate_hz`` and record q at each sample.

        Between samples the target moves linearly over ``substeps`` substeps from the previous
        target (for the first sample: from the start posture's tool tips). The first samples
        include the approach from q0 (speed-limited); everything after that is within tolerance
        on reachable targets.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3) or (B, T, 2, 3)
            [left, right] tool-tip targets (m, world).
        offsets : TensorLike, shape (2, 3) or (T, 2, 3); batched (B, 2, 3) or (B, T, 2, 3)
            Tool offsets.
        q0 : TensorLike, shape (n,) or (B, n), optional
            Start posture (default: the default posture).
        return_residual : bool, default False
            Also return the residual.

        Returns
        -------
        q : torch.Tensor, shape (T, n) or (B, T, n)
            The joint angles at the samples.
        residual : torch.Tensor, shape (T, 2) or (B, T, 2)
            With ``return_residual``: the per-hand tool-tip residual (m) at the samples (also in
            ``last_residual``).
        """
        x, d, batched = self.prepare_sequence(targets, offsets)
        B, T = x.shape[:2]
        q = self._q0(q0, B)
        N = self.settings.substeps
        alpha = self.nullspace_step
        # the start tool tips through the reference kinematics, as the ground truth of the paper
        # runs were recorded (bit-identical data; equal to robot.tool_tips to float rounding)
        prev = self.robot.reference_tool_tips(q, d[:, 0])
        out = torch.empty(B, T, self.robot.dof, dtype=q.dtype, device=q.device)
        for t in range(T):
            xt, dt_ = x[:, t], d[:, t]
            for k in range(1, N + 1):
                xd = prev + (xt - prev) * (k / N)
                q = self.step(q, xd, dt_, alpha).q
            out[:, t] = q
            prev = xt
        res = self._residual(out, x, d)
        self.last_residual = res if batched else res[0]
        q_out = out if batched else out[0]
        return (q_out, self.last_residual) if return_residual else q_out

    @torch.no_grad()
    def solve(self, targets: TensorLike, offsets: TensorLike, q0: TensorLike | None = None, *,
              tol: float = 1e-4, step_tol: float = 1e-5, max_iter: int = 400,
              alpha: float | None = None, return_residual: bool = False,
              full: bool = False) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor] | SolveResult:
        """Iterate ``step`` on static targets until converged (iterative IK).

        Converged when every tool tip is within ``tol`` of its target and the largest joint step
        is below ``step_tol`` (the posture has settled in the null space); a target out of reach
        stops when the posture is stationary (best effort, large residual). Each iteration is one
        control substep on the fixed targets: joint-speed limits act as a trust region (``dt``
        per iteration). The fixed point is the same as ``track``'s, so both give the same
        posture for the same target and offset. Converged targets leave the batch early.

        Parameters
        ----------
        targets : TensorLike, shape (..., 2, 3)
            Tool-tip targets.
        offsets : TensorLike, shape (2, 3) or broadcastable (..., 2, 3)
            Tool offsets.
        q0 : TensorLike, shape (n,) or (..., n), optional
            Start posture (default: the default posture).
        tol : float, default 1e-4
            Tool-tip tolerance (m).
        step_tol : float, default 1e-5
            Largest joint step (rad) of a settled posture.
        max_iter : int, default 400
            Iteration limit.
        alpha : float, optional
            The null-space step (default 1/(1+κ), the largest that cannot oscillate inside a
            limit margin).
        return_residual : bool, default False
            Also return the per-hand residual (..., 2).
        full : bool, default False
            Return a ``SolveResult`` ``(q, residual, converged (...), iterations)``.

        Returns
        -------
        torch.Tensor or tuple or SolveResult
            ``q`` (..., n); ``(q, residual)`` with ``return_residual``; a ``SolveResult`` with
            ``full``.

        Raises
        ------
        ValueError
            For targets or offsets of the wrong shape, batch shapes that do not broadcast, or
            ``tol <= 0`` / ``max_iter < 1``.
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
        PostureTask.check_alpha(alpha, self.settings.limit_gain)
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
            qa, _, dq = self.step(qa, xa, da, alpha)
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


_STEP = tuple.__new__       # Step from a tuple of three without NamedTuple's Python __new__


def _into(out: Step | Sequence[torch.Tensor], s: Step) -> Step:
    """Copy the step ``s`` into the tensors ``out`` (``step``'s ``out=``), checked first."""
    try:
        if isinstance(out, torch.Tensor):
            raise TypeError
        qo, eo, do = out
    except (TypeError, ValueError):
        raise TypeError(f"out must be a Step or three tensors (q, error, dq), got "
                        f"{type(out).__name__}") from None
    for name, o, v in zip(Step._fields, (qo, eo, do), s):
        if not isinstance(o, torch.Tensor):
            raise TypeError(f"out.{name} must be a tensor, got {type(o).__name__}")
        if o.shape != v.shape or o.dtype != v.dtype or o.device != v.device:
            raise ValueError(f"out.{name} must be a {v.dtype} tensor of shape "
                             f"{tuple(v.shape)} on {v.device}, got {o.dtype} "
                             f"{tuple(o.shape)} on {o.device}")
    for o, v in zip((qo, eo, do), s):
        o.copy_(v)
    return out if type(out) is Step else Step(qo, eo, do)
