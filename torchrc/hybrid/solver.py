"""``HybridIK``: the learned feed-forward guess refined by the controller's feedback step.

The paper's outlook (section V.A): "the integration of an additional feedback control loop ... to
implement a fine-tuning of the kinematic solution and improve the accuracy". For targets
``x*`` (2, 3) and offsets ``d`` (2, 3)::

    q_0     = clamp(model.predict(x*, d))            feed-forward guess (or the default posture /
                                                      the previous solution without a model)
    q_{k+1} = step(q_k, x*, d)                        k < steps, until max_hand |F(q_k, d) - x*| <= tol

``step`` is ONE substep of ``torchrc.robot.WholeBodyController`` — the same code, not a copy:
a damped (Levenberg-Marquardt), weighted pseudo-inverse step on both tool tips (eq. 1), the
null-space pull to the controller's default posture with joint-limit avoidance, hard joint
limits, the head gaze, and (optionally) the joint-speed limit as a trust region. Because the
controller's redundancy resolution is history-free, the refined posture is the one the
controller itself converges to, and the learned guess only has to be close to it.

On the CPU the whole loop (steps until ``tol``, per-query early stop, the tasks and limits) is
one call of the controller's native route (``torchrc.robot.native_step``); elsewhere (GPU)
the torch route of the same step. A control loop calls ``HybridIK.step`` once per cycle
(``reset`` first): one network step, then refinement from the network's guess or the last
solution, whichever is closer to the targets.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

from torchrc.data.inputs import as_inputs, split_inputs
from torchrc.robot import ToolKinematics, WholeBodyController
from torchrc.robot.inputs import robot_tensor
from torchrc.robot.native_step import pair_addresses
from torchrc.robot.tasks import PostureTask
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from torchrc.robot.native_step import NativeStep

__all__ = ["HybridIK", "RefineResult"]


class RefineResult(NamedTuple):
    """What ``HybridIK.refine`` returns."""

    q: torch.Tensor          # (B, n) refined joint angles
    residual: torch.Tensor   # (B, 2) per-hand tool-tip distance, m
    steps: torch.Tensor      # (B,) refinement steps each query took


def _array(v, name: str) -> np.ndarray:
    """A float64 numpy view (or copy) of a CPU tensor / array-like, for the native route; the
    kernel checks finiteness. ``ValueError`` naming ``name`` for non-real dtypes or GPU tensors."""
    if isinstance(v, torch.Tensor):
        if v.dtype is torch.float64 and v.is_cpu:
            return v.detach().resolve_neg().numpy()
        if not (v.is_floating_point() or v.dtype in (torch.int32, torch.int64)):
            raise ValueError(f"{name} must be a float tensor, got dtype {v.dtype}")
        return v.detach().cpu().to(torch.float64).numpy()
    a = np.asarray(v)
    if a.dtype == np.float64:
        return a
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be real numbers, got dtype {a.dtype}")
    return a.astype(np.float64)


_F64 = np.dtype(np.float64)
_PAIR = (2, 3)
_NO_PREV = np.zeros(0)


def _check_steps(steps, name: str = "steps") -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ValueError(f"{name} must be an int >= 0, got {steps!r}")
    return int(steps)


class HybridIK:
    """Learned inverse kinematics plus up to ``steps`` feedback refinement steps.

    Parameters
    ----------
    model : object or None
        Any model of the protocol (``predict(targets (T, 2, 3), offsets) -> (T, n)``:
        reservoir, ESN, MLP, GRU) or ``None`` ("no model": start from the default posture for
        ``solve``, from the previous solution in ``track`` and ``step``). An MLP
        baseline in eval mode is asked through its native forward in ``solve`` and
        ``step`` (``torchrc.hybrid.guess``), other models through torch.
    robot : ToolKinematics
        The robot the model was trained for.
    steps : int, default 3
        Maximum refinement steps per query (0: the bare feed-forward answer).
    tol : float, default 1e-4
        Stop refining a query once both tool tips are within ``tol`` metres.
    controller : WholeBodyController, optional
        The controller whose step refines (default: a new one with default settings, i.e. the
        ground-truth controller, with ``backend="auto"``). Where it has a native route (CPU)
        the whole refinement runs there, at any batch size.
    speed_limit : bool, default False
        Apply the controller's joint-speed limit per step (a trust region of ``dt`` of motion
        per step). Off by default: a refinement step is a solver iteration, not a motion.
    alpha : float, optional
        Null-space step per refinement step (default ``1/(1+κ)``, as ``controller.solve``).
    restart_every : int, default 25
        A query not within ``tol`` after this many steps restarts from the next of
        ``restart_postures`` (the best posture of all attempts is returned; ``steps`` stays the
        budget of all attempts together); 0: never. Only runs with budgets beyond it (far
        targets); the default budget of 3 steps never restarts.
    restarts : int, default 8
        Number of restart postures, drawn once (seed 0) halfway between the default posture and
        uniform postures within the limits: ``restart_postures`` (R, n).
    guess_settle_steps : int, optional
        Settling steps of a recurrent model's cold guess in ``solve`` (the reservoir model's
        native settle + query, ``torchrc.hybrid.reservoir_guess``): fewer steps give a
        rougher guess sooner, the refinement does the rest. Default: the model's own
        (its ``predict`` protocol). Only where that native guess applies (the torch route
        keeps the model's own); streams (``step``) and ``track`` are not affected.

    Raises
    ------
    ValueError
        Negative ``steps`` or ``guess_settle_steps``, a bad ``tol`` or ``alpha``, a controller
        or model of another robot.
    TypeError
        A model without ``predict``.
    """

    def __init__(self, model: object | None, robot: ToolKinematics, steps: int = 3,
                 tol: float = 1e-4, *, controller: WholeBodyController | None = None,
                 speed_limit: bool = False, alpha: float | None = None,
                 restart_every: int = 25, restarts: int = 8,
                 guess_settle_steps: int | None = None) -> None:
        steps = _check_steps(steps)
        #: settling steps of a recurrent model's cold guess (None: the model's own)
        self.guess_settle_steps = None if guess_settle_steps is None else \
            _check_steps(guess_settle_steps, "guess_settle_steps")
        restart_every, restarts = _check_steps(restart_every), _check_steps(restarts)
        if not (tol > 0 and tol < float("inf")):
            raise ValueError(f"tol must be finite and > 0, got {tol}")
        if model is not None and not callable(getattr(model, "predict", None)):
            raise TypeError(f"model must have predict(targets, offsets) or be None, got "
                            f"{type(model).__name__}")
        self.model, self.robot = model, robot
        self.steps, self.tol, self.speed_limit = steps, float(tol), bool(speed_limit)
        self.controller = controller if controller is not None else \
            WholeBodyController(robot, backend="auto")
        if self.controller.robot is not robot and self.controller.robot.joint_names != robot.joint_names:
            raise ValueError("controller was built for another robot")
        s = self.controller.settings
        self.alpha = 1.0 / (1.0 + s.limit_gain) if alpha is None else float(alpha)
        PostureTask.check_alpha(self.alpha, s.limit_gain)
        self._check_model_robot()
        self.restart_every = restart_every if restarts else 0
        q_def = self.controller.default_posture
        g = torch.Generator().manual_seed(0)
        u = torch.rand(restarts, robot.dof, generator=g, dtype=torch.float64).to(q_def)
        #: (R, n) the restart postures (see ``restart_every``)
        self.restart_postures = q_def + 0.5 * (robot.lower + (robot.upper - robot.lower) * u
                                                - q_def)
        #: the online learner of ``step(adapt=True)`` / ``track(adapt=True)`` (made on first use)
        self.learner = None
        self._plain = None
        self._views: dict = {}           # numpy views of live tensors, by name (see _np)
        self._guess_fn: tuple = (None, None)
        self._last: tuple = (None, None)
        self._info: np.ndarray | None = None   # [steps, residual (2,), q] of the one-query lane
        self.reset()

    def _check_model_robot(self) -> None:
        mine = getattr(self.robot, "name", None)
        hp = getattr(getattr(self.model, "hparams", None), "get", None)
        theirs = hp("robot") if hp is not None else None
        if theirs is not None and mine is not None and str(theirs) != str(mine):
            from torchrc.robot.load import robot_identity  # a robot.yaml path: its name

            theirs = robot_identity(theirs)
        if theirs is not None and mine is not None and str(theirs) != str(mine):
            raise ValueError(f"the model was trained for robot {theirs!r}, not {mine!r}")

    def __repr__(self) -> str:
        m = "None" if self.model is None else type(self.model).__name__
        return f"HybridIK(model={m}, robot={self.robot.name!r}, steps={self.steps}, tol={self.tol})"

    @property
    def native(self) -> NativeStep | None:
        """The controller's native route (None off the CPU or with ``backend="torch"``)."""
        return self.controller.native

    @property
    def last_residual(self) -> torch.Tensor | None:
        """Per-hand residual (m) of the last ``solve`` (2,) / ``step`` (2,) / ``track`` (T, 2)."""
        if self._info is not None:
            self._unpack()
        return self._last[0]

    @last_residual.setter
    def last_residual(self, value: torch.Tensor | None) -> None:
        if self._info is not None:
            self._unpack()
        self._last = (value, self._last[1])

    @property
    def last_steps(self) -> torch.Tensor | None:
        """Refinement steps the last ``solve`` / ``step`` (0-d) or ``track`` (T,) took."""
        if self._info is not None:
            self._unpack()
        return self._last[1]

    @last_steps.setter
    def last_steps(self, value: torch.Tensor | None) -> None:
        if self._info is not None:
            self._unpack()
        self._last = (self._last[0], value)

    def _unpack(self) -> None:
        """``last_residual``, ``last_steps`` from the one-query lane's info buffer (converted on
        first read: a control loop that does not read them does not pay for them)."""
        info, self._info = self._info, None
        self._last = (torch.from_numpy(info[1:3].copy()).to(self.robot.dtype),
                      torch.tensor(int(info[0])))

    def _np(self, name: str, t: torch.Tensor) -> np.ndarray:
        """A float64 numpy view of the live tensor ``t`` (made once per tensor object; a float64
        CPU view follows in-place changes, a copy of another dtype is re-made every call)."""
        key, view = self._views.get(name, (None, None))
        if key is not t or view is None:
            view = _array(t, name)
            shared = t.dtype is torch.float64 and t.is_cpu and not t.is_neg() \
                and view.flags.c_contiguous
            self._views[name] = (t if shared else None, view)
        return view

    def _native_start(self):
        """The native guess for one query: ``fn(x, d) -> q0 (n,)`` float64 (the default posture
        without a model, the model's native forward, ``torchrc.hybrid.guess``), or None
        (ask the model through torch)."""
        m = self.model
        if m is None:
            return lambda x, d: self._np("default_posture", self.controller.default_posture)
        if getattr(m, "training", False):
            return None
        key, fn = self._guess_fn
        settle = self.guess_settle_steps
        if key is not m or (fn is not None and getattr(fn, "cold", False)
                            and fn.settle_steps != settle):
            from torchrc.hybrid.guess import native_guess

            fn = native_guess(m, settle)
            self._guess_fn = (m, fn)
        return fn

    def _native_np(self, q0: np.ndarray, x: np.ndarray, d: np.ndarray, steps: int,
                   chain: bool = False) -> tuple:
        """One native refinement call on numpy arrays: q0 (B, K, n) candidate starts, x, d
        (B, 2, 3) -> (q (B, n), residual (B, 2), steps (B,)) float64 numpy."""
        return self.native.refine(q0, x, d, steps, self.tol, self.alpha, self.speed_limit,
                                  chain, self._np("restart_postures", self.restart_postures),
                                  self.restart_every)

    def _lane(self, native: NativeStep, q0: np.ndarray, targets, offsets,
              steps: int) -> torch.Tensor:
        """The one-query lane from q0 (K * n,): float64 CPU (2, 3) tensors go to the kernel by
        address (only their attributes checked), anything else through ``_pair``."""
        ptrs = pair_addresses(targets, offsets)
        if ptrs is None:
            return self._one(native, q0, *self._pair(targets, offsets), steps)
        return self._one(native, q0, *ptrs, steps, native.refine_one_ptr)

    def _one(self, native: NativeStep, q0: np.ndarray, x, d, steps: int,
             kernel=None) -> torch.Tensor:
        """The one-query lane: q0 (K * n,) candidate starts, x, d (2, 3) C-contiguous float64
        (or their addresses, with ``kernel=native.refine_one_ptr``) -> q (n,);
        ``last_residual``, ``last_steps`` (and the stream's last solution) kept in the info
        buffer."""
        n = self.robot.dof
        q, info = np.empty(n), np.empty(n + 3)
        (native.refine_one if kernel is None else kernel)(
            q0, x, d, steps, self.tol, self.alpha, self.speed_limit,
            self._np("restart_postures", self.restart_postures), self.restart_every, q, info)
        self._info = info
        qt = torch.from_numpy(q)
        return qt if self.robot.dtype is torch.float64 else qt.to(self.robot.dtype)

    def _guessed(self, native: NativeStep, start, prev: np.ndarray, targets, offsets,
                 steps: int) -> torch.Tensor:
        """The one-query lane with a native guess ``start``: the guess and the refinement from
        the closer of it and ``prev`` (n,) ((0,): none) in one native call where the guess
        offers it (``refine_one``; float64 CPU (2, 3) tensors by address, ``refine_one_ptr``),
        else the guess, then the lane."""
        fused = getattr(start, "refine_one", None)
        ptrs = None if fused is None else pair_addresses(targets, offsets)
        if ptrs is not None:
            fused, x, d = start.refine_one_ptr, *ptrs
        else:
            x, d = self._pair(targets, offsets)
        if fused is None:           # any guess: (n,) float64 for the one-query kernel
            g = np.ascontiguousarray(start(x, d), np.float64).reshape(-1)
            return self._one(native, g if prev.shape[0] == 0 else np.concatenate((g, prev)),
                             x, d, steps)
        n = self.robot.dof
        q, info = np.empty(n), np.empty(n + 3)
        fused(native, prev, x, d, steps, self.tol, self.alpha, self.speed_limit,
              self._np("restart_postures", self.restart_postures), self.restart_every, q, info)
        self._info = info
        qt = torch.from_numpy(q)
        return qt if self.robot.dtype is torch.float64 else qt.to(self.robot.dtype)

    # ------------------------------------------------------------------ inputs
    def inputs(self, targets: TensorLike, offsets: TensorLike) -> tuple[torch.Tensor, torch.Tensor]:
        """Validated targets and offsets in the robot's dtype.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            Tool-tip targets [left, right] (m).
        offsets : TensorLike, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).

        Returns
        -------
        targets, offsets : torch.Tensor, shape (T, 2, 3)

        Raises
        ------
        ValueError
            NaN/inf, wrong shapes.
        """
        return self._validated(targets, offsets)[1:]

    def _validated(self, targets, offsets):
        """-> the network input u (T, 12) and the targets, offsets (T, 2, 3) it holds."""
        rb = self.robot
        u = as_inputs(targets, offsets, dtype=rb.dtype, device=rb.device)
        x, d = split_inputs(u)
        return u, x.contiguous(), d.contiguous()

    def feed_forward(self, targets: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """The model's answer, clamped to the joint limits (no refinement).

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            Tool-tip targets [left, right] (m).
        offsets : TensorLike, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).

        Returns
        -------
        torch.Tensor, shape (T, n)
            Joint angles in the robot's dtype.
        """
        return self.robot.clamp(self._guess(*self._validated(targets, offsets)))

    def _guess(self, u, x, d) -> torch.Tensor:
        """The model's raw answer (T, n) in the robot's dtype (``refine`` clamps it), for the
        validated inputs of ``_validated``. A torchrc model in eval mode is asked through its
        raw protocol ``predict_u`` on u (the inputs are validated already; the same answer as
        ``predict`` before clamping)."""
        m = self.model
        if m is None:
            return self.controller.default_posture.expand(x.shape[0], -1).clone()
        # an IKModule exists only once its module is loaded: the check never imports Lightning
        base = sys.modules.get("torchrc.models.base")
        if base is not None and isinstance(m, base.IKModule) and not m.training:
            with torch.no_grad():
                q = m.predict_u(u.to(dtype=m.dtype, device=m.device))
        else:
            q = torch.as_tensor(m.predict(x, d))
        return q.to(dtype=self.robot.dtype, device=self.robot.device)

    # ------------------------------------------------------------------ refinement
    def residual(self, q: TensorLike, targets: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """Per-hand tool-tip distance, through the robot's forward kinematics.

        Parameters
        ----------
        q : TensorLike, shape (B, n)
            Joint angles.
        targets, offsets : TensorLike, shape (B, 2, 3)
            Tool-tip targets and tool offsets (m).

        Returns
        -------
        torch.Tensor, shape (B, 2)
            Distances in metres.
        """
        return torch.linalg.vector_norm(self.robot.tool_tips(q, offsets) - targets, dim=-1)

    def _native_ok(self, *ts) -> bool:
        return self.native is not None and all(
            t.is_cpu and not (t.requires_grad and torch.is_grad_enabled()) for t in ts)

    @torch.no_grad()
    def refine(self, q: TensorLike, targets: TensorLike, offsets: TensorLike,
               steps: int | None = None) -> RefineResult:
        """Up to ``steps`` controller steps from q towards the targets.

        q is clamped to the joint limits first; queries within ``tol`` stop early (they take no
        further step). Any float dtype is accepted (computed in the robot's). On the CPU the
        whole loop is one native call.

        Parameters
        ----------
        q : TensorLike, shape (B, n)
            Start joint angles.
        targets, offsets : TensorLike, shape (B, 2, 3)
            Tool-tip targets and tool offsets (m).
        steps : int, optional
            Step budget (default ``self.steps``).

        Returns
        -------
        RefineResult
            The refined q (B, n), the per-hand residual (B, 2) in metres and the number of
            steps each query took (B,).

        Raises
        ------
        ValueError
            NaN/inf, wrong shapes, a negative ``steps``.
        """
        steps = self.steps if steps is None else _check_steps(steps)
        rb, n = self.robot, self.robot.dof
        q = robot_tensor(rb, q, "q")
        targets = robot_tensor(rb, targets, "targets")
        offsets = robot_tensor(rb, offsets, "offsets")
        if q.ndim != 2 or q.shape[1] != n or targets.shape != (q.shape[0], 2, 3) \
                or offsets.shape != targets.shape:
            raise ValueError(f"refine needs q (B, {n}), targets and offsets (B, 2, 3); got "
                             f"{tuple(q.shape)}, {tuple(targets.shape)}, {tuple(offsets.shape)}")
        if self._native_ok(q, targets, offsets):
            return self._native_refine(q.numpy()[:, None], targets.numpy(), offsets.numpy(),
                                       steps)
        ctrl = self.controller
        q, res, taken = _restarted(
            rb.clamp(q).clone(), targets, offsets, steps, self.tol, self.residual,
            lambda q, x, d: ctrl.step(q, x, d, self.alpha, limit_speed=self.speed_limit).q,
            rb.clamp(self.restart_postures), self.restart_every)
        return RefineResult(q, res, taken)

    def _native_refine(self, q0, x, d, steps, chain: bool = False) -> RefineResult:
        """One native call: q0 (B, K, n) candidate starts, x, d (B, 2, 3) numpy arrays."""
        q, res, taken = self._native_np(q0, x, d, steps, chain)
        q, res = torch.from_numpy(q), torch.from_numpy(res)
        dt = self.robot.dtype
        if dt is not torch.float64:
            q, res = q.to(dt), res.to(dt)
        return RefineResult(q, res, torch.from_numpy(taken))

    # ------------------------------------------------------------------ public API
    def solve(self, targets: TensorLike, offsets: TensorLike, *,
              steps: int | None = None) -> torch.Tensor:
        """One query: the model's guess (the default posture without a model), refined.

        A recurrent model settles on the query as its ``predict`` protocol does; then up to
        ``steps`` refinement steps. ``last_residual`` (2,) holds the per-hand residual (m),
        ``last_steps`` the steps taken. Without a model or with a native guess (an MLP) the
        call is a few cheap checks plus one native call.

        Parameters
        ----------
        targets : TensorLike, shape (2, 3)
            Tool-tip targets [left, right] (m).
        offsets : TensorLike, shape (2, 3)
            Tool offsets (m).
        steps : int, optional
            Step budget (default ``self.steps``).

        Returns
        -------
        torch.Tensor, shape (n,)
            Joint angles within the limits.

        Raises
        ------
        ValueError
            NaN/inf, wrong shapes, a negative ``steps``.
        """
        steps = self.steps if steps is None else _check_steps(steps)
        native = self.controller.native
        if native is not None:          # cheap checks, the native guess, one native call
            if self.model is None:
                return self._lane(native, self._np("default_posture",
                                                   self.controller.default_posture),
                                  targets, offsets, steps)
            start = self._native_start()
            if start is not None:
                return self._guessed(native, start, _NO_PREV, targets, offsets, steps)
        x, d = self._point(targets, "targets"), self._point(offsets, "offsets")
        u, x, d = self._validated(x[None], d[None])
        out = self.refine(self._guess(u, x, d), x, d, steps=steps)
        self.last_residual, self.last_steps = out.residual[0], out.steps[0]
        return out.q[0]

    def _pair(self, targets, offsets) -> tuple[np.ndarray, np.ndarray]:
        """targets, offsets as C-contiguous (2, 3) float64 numpy arrays (views where possible;
        the kernels check finiteness); ``ValueError`` for other shapes or non-real values."""
        try:               # the common case first: float64 CPU tensors without grad
            x, d = targets.numpy(), offsets.numpy()
            if x.dtype is _F64 and d.dtype is _F64 and x.shape == _PAIR and d.shape == _PAIR \
                    and x.flags.c_contiguous and d.flags.c_contiguous:
                return x, d
        except (AttributeError, TypeError, RuntimeError):
            pass
        x, d = _array(targets, "targets"), _array(offsets, "offsets")
        if x.shape != (2, 3) or d.shape != (2, 3):
            self._point(targets, "targets"), self._point(offsets, "offsets")  # the error
        return np.ascontiguousarray(x), np.ascontiguousarray(d)

    def _point(self, v, name) -> torch.Tensor:
        """A validated (2, 3) point set in the robot's dtype/device (cheap: one finiteness
        check)."""
        t = v if isinstance(v, torch.Tensor) else torch.as_tensor(np.asarray(v, np.float64))
        if t.shape != (2, 3):
            raise ValueError(f"{name} must have shape (2, 3), got {tuple(t.shape)} "
                             "(use track for sequences)")
        return robot_tensor(self.robot, t, name)

    def track(self, targets: TensorLike, offsets: TensorLike, adapt: bool = False, *,
              steps: int | None = None, learner: object | None = None) -> torch.Tensor:
        """A trajectory, each sample refined.

        With a model: its feed-forward answer for every sample (recurrent models run their
        dynamics along the sequence), each refined. Without one: sample t starts from the refined
        solution of sample t-1 (warm start; the first from the default posture).
        ``adapt=True`` additionally trains the model online on its own refined answers
        (feedback-error learning, ``torchrc.hybrid.adapter_for``: for a reservoir, RLS with
        the trained skill as prior, so it does not forget; ``learner=`` another rule, e.g.
        ``ReservoirAdapter(model)`` for plain BPDC); afterwards ``model.predict`` is the adapted
        feed-forward answer. ``last_residual`` (T, 2) and ``last_steps`` (T,) describe the result.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            Tool-tip targets [left, right] (m).
        offsets : TensorLike, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).
        adapt : bool, default False
            Learn online from the refined answers.
        steps : int, optional
            Step budget per sample (default ``self.steps``).
        learner : object, optional
            The online rule for ``adapt=True`` (default ``torchrc.hybrid.adapter_for``).

        Returns
        -------
        torch.Tensor, shape (T, n)
            Joint angles within the limits.

        Raises
        ------
        ValueError
            NaN/inf, wrong shapes, a negative ``steps``.
        """
        steps = self.steps if steps is None else _check_steps(steps)
        if adapt:
            from torchrc.hybrid.adapt import adapter_for

            learner = learner if learner is not None else adapter_for(self.model)
            return learner.track(self, targets, offsets, steps=steps)
        u, x, d = self._validated(targets, offsets)
        if self.model is not None:
            q, res, taken = self.refine(self._guess(u, x, d), x, d, steps=steps)
        elif self._native_ok(x):
            q0 = self.controller.default_posture.expand(x.shape[0], 1, -1)
            q, res, taken = self._native_refine(q0.numpy(), x.numpy(), d.numpy(), steps,
                                                chain=True)
        else:
            T = x.shape[0]
            q = torch.empty(T, self.robot.dof, dtype=x.dtype, device=x.device)
            res = x.new_empty(T, 2)
            taken = torch.zeros(T, dtype=torch.long)
            prev = self.controller.default_posture[None]
            for t in range(T):
                o = self.refine(prev, x[t : t + 1], d[t : t + 1], steps=steps)
                q[t], res[t], taken[t] = o.q[0], o.residual[0], o.steps[0]
                prev = o.q
        self.last_residual, self.last_steps = res, taken
        return q

    def predict(self, targets: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """The model protocol (= ``track`` without adaptation), so every sweep runs on it.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            Tool-tip targets [left, right] (m).
        offsets : TensorLike, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).

        Returns
        -------
        torch.Tensor, shape (T, n)
            Joint angles within the limits.
        """
        return self.track(targets, offsets, adapt=False)

    # ------------------------------------------------------------------ streaming
    def reset(self) -> None:
        """Start a new stream: the next ``step`` resets and settles the network on its
        inputs and has no previous solution."""
        self._q_prev = None
        self._started = False

    @torch.no_grad()
    def step(self, targets: TensorLike, offsets: TensorLike, adapt: bool = False, *,
             steps: int | None = None, learner: object | None = None) -> torch.Tensor:
        """One control cycle.

        One network step on u = [offsets, targets] (the first after ``reset`` settles the
        network as ``predict`` does), then up to ``steps`` refinement steps from the network's
        guess or the last solution, whichever is closer to the targets (max-hand distance).
        Without a model: from the last solution (the default posture after ``reset``).
        ``adapt=True`` also learns from the refined answer (the learner of ``track``,
        kept in ``self.learner``; ``learner=`` sets it). ``last_residual`` (2,) and
        ``last_steps`` describe the result. Without a model, or with a native guess (an MLP)
        and ``adapt=False``, the call is a few cheap checks plus one native call.

        Parameters
        ----------
        targets : TensorLike, shape (2, 3)
            Tool-tip targets [left, right] (m).
        offsets : TensorLike, shape (2, 3)
            Tool offsets (m).
        adapt : bool, default False
            Also learn online from the refined answer.
        steps : int, optional
            Step budget (default ``self.steps``).
        learner : object, optional
            The online rule (kept in ``self.learner`` with ``adapt=True``).

        Returns
        -------
        torch.Tensor, shape (n,)
            Joint angles within the limits.

        Raises
        ------
        ValueError
            NaN/inf, wrong shapes, a negative ``steps``.
        """
        steps = self.steps if steps is None else _check_steps(steps)
        native = self.controller.native
        if native is not None and not adapt and learner is None:
            # cheap checks, the native guess, one native call
            prev = self._q_prev
            if self.model is None:     # from the last solution (the default posture first)
                q = self._lane(native, self._np("default_posture",
                                                self.controller.default_posture)
                               if prev is None else prev, targets, offsets, steps)
                self._q_prev = self._info[3:]
                return q
            start = self._native_start()
            if getattr(start, "cold", False):  # a recurrent model's cold guess: the stream steps it
                start = None
            if start is not None:      # the guess and the last solution: the closer one
                q = self._guessed(native, start, _NO_PREV if prev is None else prev, targets,
                                  offsets, steps)
                self._q_prev = self._info[3:]
                return q
        x, d = self._point(targets, "targets")[None], self._point(offsets, "offsets")[None]
        starts = [] if self._q_prev is None else [self._prev()]
        runner = None
        if self.model is not None:
            runner = self._runner(adapt, learner)
            u = torch.cat([d.reshape(1, 6), x.reshape(1, 6)], -1)
            if not self._started:
                runner.begin(u)
                self._started = True
            with torch.enable_grad() if adapt else torch.no_grad():
                q_ff = runner.forward_step(u).to(self.robot.dtype)
            starts.insert(0, q_ff.reshape(1, -1))
        elif not starts:
            starts = [self.controller.default_posture[None]]
        q0 = torch.stack(starts, 1)                                     # (1, K, n)
        if self._native_ok(x):
            out = self._native_refine(q0.numpy(), x.numpy(), d.numpy(), steps)
        else:
            res0 = torch.stack([self.residual(self.robot.clamp(s), x, d).amax(-1)
                                for s in starts])
            out = self.refine(starts[int(res0.argmin())], x, d, steps=steps)
        if adapt:
            with torch.enable_grad():
                runner.update(out.q)
        self._q_prev = out.q[0].detach().cpu().to(torch.float64).numpy().copy()
        self.last_residual, self.last_steps = out.residual[0], out.steps[0]
        return out.q[0]

    def _prev(self) -> torch.Tensor:
        """The last solution (1, n) in the robot's dtype and device."""
        return torch.from_numpy(self._q_prev[None]).to(dtype=self.robot.dtype,
                                                       device=self.robot.device)

    def _runner(self, adapt: bool, learner):
        """The object that runs the network per step: the learner (adapt=True) or a learner
        with learning off; both act on the same network state."""
        from torchrc.hybrid.adapt import adapter_for, runner_for

        if adapt:
            if learner is not None:
                self.learner = learner
            elif self.learner is None:
                self.learner = adapter_for(self.model)
            return self.learner
        if learner is not None:
            return learner
        if self._plain is None:
            self._plain = runner_for(self.model)
        return self._plain


def _restarted(q, x, d, steps: int, tol: float, residual, step, restarts, every: int):
    """``_refine_loop`` with restarts (the rule of the native kernel): attempts of ``every``
    steps (the last one: the rest of the budget), each unconverged query restarting from the
    next row of ``restarts`` (R, n); the best posture of all attempts per query."""
    R = restarts.shape[0] if every > 0 else 0
    q, res, taken = _refine_loop(q, x, d, min(steps, every) if R else steps, tol, residual, step)
    for a in range(R):
        todo = ((res > tol).any(-1) & (taken < steps)).nonzero().flatten()
        if todo.shape[0] == 0:
            break
        left = steps - int(taken[todo[0]])         # the same for all: each ran every attempt
        qa = restarts[a].expand(todo.shape[0], -1).clone()
        qa, ra, ta = _refine_loop(qa, x[todo], d[todo], min(left, every) if a + 1 < R else left,
                                  tol, residual, step)
        taken[todo] += ta
        better = ra.amax(-1) < res[todo].amax(-1)
        q[todo[better]], res[todo[better]] = qa[better], ra[better]
    return q, res, taken


def _refine_loop(q, x, d, steps: int, tol: float, residual, step):
    """The refinement loop on torch tensors (the GPU / torch route): q (B, n) is refined in
    place; -> (q, residual (B, 2), steps taken (B,)). Only the active queries are stepped."""
    B = q.shape[0]
    taken = torch.zeros(B, dtype=torch.long, device=q.device)
    res = residual(q, x, d)
    active = (res > tol).any(-1).nonzero().flatten()
    for _ in range(steps):
        if active.shape[0] == 0:
            break
        qa = step(q[active], x[active], d[active])
        q[active] = qa
        taken[active] += 1
        ra = residual(qa, x[active], d[active])
        res[active] = ra
        active = active[(ra > tol).any(-1)]
    return q, res, taken
