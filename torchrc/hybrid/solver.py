"""``HybridIK``: the learned feed-forward guess refined by the controller's feedback step.

The paper's outlook (section V.A): "the integration of an additional feedback control loop ... to
implement a fine-tuning of the kinematic solution and improve the accuracy". For targets
``x*`` (2, 3) and offsets ``d`` (2, 3)::

    q_0     = clamp(model.predict(x*, d))            feed-forward guess (or the default posture /
                                                      the previous solution without a model)
    q_{k+1} = step(q_k, x*, d)                        k < steps, until max_hand |F(q_k, d) - x*| <= tol

``step`` is ONE substep of :class:`torchrc.robot.WholeBodyController` — the same code, not a copy:
a damped (Levenberg-Marquardt), weighted pseudo-inverse step on both tool tips (eq. 1), the
null-space pull to the controller's default posture with joint-limit avoidance, hard joint
limits, the head gaze, and (optionally) the joint-speed limit as a trust region. Because the
controller's redundancy resolution is history-free, the refined posture is the one the
controller itself converges to, and the learned guess only has to be close to it.
"""

from __future__ import annotations

import sys
from typing import NamedTuple

import numpy as np
import torch

from torchrc.data.inputs import as_inputs, split_inputs
from torchrc.robot import WholeBodyController
from torchrc.robot.tasks import PostureTask

__all__ = ["HybridIK", "RefineResult"]


class RefineResult(NamedTuple):
    """What :meth:`HybridIK.refine` returns."""

    q: torch.Tensor          # (B, n) refined joint angles
    residual: torch.Tensor   # (B, 2) per-hand tool-tip distance, m
    steps: torch.Tensor      # (B,) refinement steps each query took


class HybridIK:
    """Learned inverse kinematics plus up to ``steps`` feedback refinement steps.

    Parameters
    ----------
    model : any model of the protocol (``predict(targets (T, 2, 3), offsets) -> (T, n)``:
        reservoir, ESN, MLP, GRU) or ``None`` ("no model": start from the default posture for
        :meth:`solve`, from the previous solution in :meth:`track`).
    robot : the ``ToolKinematics`` the model was trained for.
    steps : maximum refinement steps per query (0: the bare feed-forward answer).
    tol : stop refining a query once both tool tips are within ``tol`` metres.
    controller : the :class:`WholeBodyController` whose step refines (default: a new one with
        default settings, i.e. the ground-truth controller, with ``backend="auto"``: its numpy
        route for small CPU batches, the torch route otherwise).
    speed_limit : apply the controller's joint-speed limit per step (a trust region of ``dt`` of
        motion per step). Off by default: a refinement step is a solver iteration, not a motion.
    alpha : null-space step per refinement step (default ``1/(1+κ)``, as ``controller.solve``).
    """

    def __init__(self, model, robot, steps: int = 3, tol: float = 1e-4, *, controller=None,
                 speed_limit: bool = False, alpha: float | None = None) -> None:
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"steps must be an int >= 0, got {steps!r}")
        if not (tol > 0 and tol < float("inf")):
            raise ValueError(f"tol must be finite and > 0, got {tol}")
        if model is not None and not callable(getattr(model, "predict", None)):
            raise TypeError(f"model must have predict(targets, offsets) or be None, got "
                            f"{type(model).__name__}")
        self.model, self.robot = model, robot
        self.steps, self.tol, self.speed_limit = int(steps), float(tol), bool(speed_limit)
        self.controller = controller if controller is not None else \
            WholeBodyController(robot, backend="auto")
        if self.controller.robot is not robot and self.controller.robot.joint_names != robot.joint_names:
            raise ValueError("controller was built for another robot")
        s = self.controller.settings
        self.alpha = 1.0 / (1.0 + s.limit_gain) if alpha is None else float(alpha)
        PostureTask.check_alpha(self.alpha, s.limit_gain)
        self._check_model_robot()

    def _check_model_robot(self) -> None:
        mine = getattr(self.robot, "name", None)
        hp = getattr(getattr(self.model, "hparams", None), "get", None)
        theirs = hp("robot") if hp is not None else None
        if theirs is not None and mine is not None and str(theirs) != str(mine):
            raise ValueError(f"the model was trained for robot {theirs!r}, not {mine!r}")

    def __repr__(self) -> str:
        m = "None" if self.model is None else type(self.model).__name__
        return f"HybridIK(model={m}, robot={self.robot.name!r}, steps={self.steps}, tol={self.tol})"

    # ------------------------------------------------------------------ inputs
    def inputs(self, targets, offsets):
        """Validated (T, 2, 3) targets and offsets in the robot's dtype (ValueError for NaN/inf)."""
        return self._validated(targets, offsets)[1:]

    def _validated(self, targets, offsets):
        """-> the network input u (T, 12) and the targets, offsets (T, 2, 3) it holds."""
        rb = self.robot
        u = as_inputs(targets, offsets, dtype=rb.dtype, device=rb.device)
        x, d = split_inputs(u)
        return u, x.contiguous(), d.contiguous()

    def feed_forward(self, targets, offsets) -> torch.Tensor:
        """The model's answer (T, n), clamped to the joint limits (no refinement)."""
        return self.robot.clamp(self._guess(*self._validated(targets, offsets)))

    def _guess(self, u, x, d) -> torch.Tensor:
        """The model's raw answer (T, n) in the robot's dtype (``refine`` clamps it), for the
        validated inputs of :meth:`_validated`. A torchrc model in eval mode is asked through its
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
    def residual(self, q, targets, offsets) -> torch.Tensor:
        """Per-hand tool-tip distance (B, 2) in metres, through the robot's forward kinematics."""
        return torch.linalg.vector_norm(self.robot.tool_tips(q, offsets) - targets, dim=-1)

    @torch.no_grad()
    def refine(self, q, targets, offsets, steps: int | None = None) -> RefineResult:
        """Up to ``steps`` controller steps from q (B, n) towards targets (B, 2, 3) / offsets.

        Queries within ``tol`` stop early (they take no further step). Returns the refined q,
        the per-hand residual (B, 2) in metres and the number of steps each query took.
        Where the controller's step takes its numpy route (``backend="auto"``, small CPU
        batches) the whole loop runs on numpy arrays (the same step, no tensor round trips).
        """
        steps = self.steps if steps is None else int(steps)
        ctrl = self.controller
        n = self.robot.dof
        if q.ndim != 2 or q.shape[1] != n or targets.shape != (q.shape[0], 2, 3) \
                or offsets.shape != targets.shape:
            raise ValueError(f"refine needs q (B, {n}), targets and offsets (B, 2, 3); got "
                             f"{tuple(q.shape)}, {tuple(targets.shape)}, {tuple(offsets.shape)}")
        if ctrl.uses_numpy(q, targets, offsets):
            fast, lo, hi = ctrl.fast_step, ctrl.fast_step.lo, ctrl.fast_step.hi
            reuse = fast.uses_kinematics   # False: the compiled step computes its own
            kin = None   # the kinematics of the last residual: the next step starts there

            def residual(q, x, d):
                nonlocal kin
                if reuse:
                    kin = fast.kinematics(q, d)
                    tips = kin[0]
                else:
                    tips = self.robot.tree.numpy_tips_and_jacobian(q, d, False)[0]
                r = tips - x
                return np.sqrt((r * r).sum(-1))

            def step(q, x, d, keep):
                k = fast.select(kin, keep) if reuse else None
                return fast(q, x, d, self.alpha, self.speed_limit, k)[0]

            q, res, taken = _refine_loop(
                np.minimum(np.maximum(q.numpy(), lo), hi), targets.numpy(), offsets.numpy(),
                steps, self.tol, residual, step, np.flatnonzero, lambda B: np.zeros(B, np.int64))
            return RefineResult(torch.from_numpy(q), torch.from_numpy(res),
                                torch.from_numpy(taken))
        q, res, taken = _refine_loop(
            self.robot.clamp(q).clone(), targets, offsets, steps, self.tol, self.residual,
            lambda q, x, d, keep: ctrl.step(q, x, d, self.alpha, limit_speed=self.speed_limit).q,
            lambda m: m.nonzero().flatten(),
            lambda B: torch.zeros(B, dtype=torch.long, device=targets.device))
        return RefineResult(q, res, taken)

    # ------------------------------------------------------------------ public API
    def solve(self, targets, offsets, *, steps: int | None = None) -> torch.Tensor:
        """One query: targets (2, 3), offsets (2, 3) -> q (n,).

        A recurrent model settles on the query as its ``predict`` protocol does; then up to
        ``steps`` refinement steps. ``last_residual`` (2,) holds the per-hand residual (m).
        """
        x = self._point(targets, "targets")
        d = self._point(offsets, "offsets")
        u, x, d = self._validated(x[None], d[None])
        out = self.refine(self._guess(u, x, d), x, d, steps=steps)
        self.last_residual, self.last_steps = out.residual[0], out.steps[0]
        return out.q[0]

    def _point(self, v, name) -> torch.Tensor:
        t = torch.as_tensor(v)
        if t.shape != (2, 3):
            raise ValueError(f"{name} must have shape (2, 3) for solve, got {tuple(t.shape)} "
                             "(use track for sequences)")
        return t

    def track(self, targets, offsets, adapt: bool = False, *, steps: int | None = None,
              learner=None) -> torch.Tensor:
        """A trajectory: targets (T, 2, 3), offsets (T, 2, 3) or (2, 3) -> q (T, n).

        With a model: its feed-forward answer for every sample (recurrent models run their
        dynamics along the sequence), each refined. Without one: sample t starts from the refined
        solution of sample t-1 (warm start; the first from the default posture).
        ``adapt=True`` additionally trains the model online on its own refined answers
        (feedback-error learning, :func:`torchrc.hybrid.adapter_for`; ``learner=`` another rule,
        e.g. ``ReservoirAdapter(model, readout="rls", protect=old_skills)``); afterwards
        ``model.predict`` is the adapted feed-forward answer.
        ``last_residual`` (T, 2) and ``last_steps`` (T,) describe the result.
        """
        if adapt:
            from torchrc.hybrid.adapt import adapter_for

            learner = learner if learner is not None else adapter_for(self.model)
            return learner.track(self, targets, offsets, steps=steps)
        u, x, d = self._validated(targets, offsets)
        if self.model is not None:
            out = self.refine(self._guess(u, x, d), x, d, steps=steps)
            q, res, taken = out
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

    def predict(self, targets, offsets) -> torch.Tensor:
        """The model protocol (= ``track`` without adaptation), so every sweep runs on it."""
        return self.track(targets, offsets, adapt=False)


def _refine_loop(q, x, d, steps: int, tol: float, residual, step, nonzero, zeros):
    """The refinement loop on torch tensors or numpy arrays (the ops passed in): q (B, n) is
    refined in place; -> (q, residual (B, 2), steps taken (B,)). ``step(q, x, d, keep)`` gets the
    rows of the last ``residual`` call it continues (bool ``keep``) with the active rows. While
    every query is still active (a single query, typically) the rows are not gathered."""
    B = q.shape[0]
    taken = zeros(B)
    res = residual(q, x, d)
    keep = (res > tol).any(-1)
    active = None if keep.all() else nonzero(keep)     # None: all B rows
    for _ in range(steps):
        if active is None:
            q = step(q, x, d, keep)
            taken += 1
            res = residual(q, x, d)
            keep = (res > tol).any(-1)
            if not keep.any():
                break
            if not keep.all():
                active = nonzero(keep)
            continue
        if active.shape[0] == 0:
            break
        qa = step(q[active], x[active], d[active], keep)
        q[active] = qa
        taken[active] += 1
        ra = residual(qa, x[active], d[active])
        res[active] = ra
        keep = (ra > tol).any(-1)
        active = active[keep]
    return q, res, taken
