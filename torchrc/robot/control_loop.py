"""A control loop of the whole-body controller's step, its state kept in place.

    loop = torchrc.robot.ControlLoop(ctrl, q0, offsets)   # q0 (n,) or (B, n); offsets (2, 3) or (B, 2, 3)
    for x in stream:                                        # targets (B, 2, 3), or (2, 3) for B = 1
        s = loop.step(x)          # q advanced in place; s is loop.result: (q, error, dq)

One ``step`` is ``WholeBodyController.step`` with the result fed back, the same numbers bitwise
(``tests/test_control_loop.py``)::

    error = |x_d - x(q, d)|          (before the step)
    dq    = the damped least-squares step of control.py (tasks, limits, gaze)
    q    <- clamp(q + dq)

The loop owns its memory: ``q`` (B, n), ``error`` (B,), ``dq`` (B, n) and ``offsets``
(B, 2, 3) are tensors the loop made once; each step overwrites the first three (clone one to
keep it) and reads the offsets (write into ``loop.offsets`` to change the tools, or pass
``offsets=`` to one step). No tensor is made per step. With a float64 CPU robot that has a
native route (``ctrl.native``), a step is one compiled call on that memory by address
(``NativeStep.out_entry``), the targets read in place when they are a C-contiguous float64 CPU
tensor of the loop's shape; anything else (numpy, lists, other dtypes or layouts) is checked and
copied into the loop's buffer first. Otherwise (float32, GPU, ``backend="torch"``) a step is
``ctrl.step(..., out=loop.result)``.

Compared with calling ``ctrl.step(q, x, d)`` in a loop: no checks of q, d or the outputs per
step (the loop made them), no output tensors made. The version counters of q, error and dq are
bumped at every step (autograd notices a saved one that changed); the loop itself is not
differentiable (``ctrl.step`` on the torch route is). NaN/inf in targets or offsets raise
``ValueError`` naming them, with nothing changed. ``alpha`` (the null-space step) is fixed at
construction (default ``ctrl.nullspace_step`` then); task parameters are read live.
"""

from __future__ import annotations

import torch

from torchrc.compat.torch import mark_written
from torchrc.robot.control import Step, WholeBodyController
from torchrc.robot.inputs import robot_tensor
from torchrc.robot.tasks import PostureTask
from torchrc.robot.tasks.base import Task
from torchrc.types import TensorLike

__all__ = ["ControlLoop"]

_T64 = torch.float64
_TENSOR = torch.Tensor


class ControlLoop:
    """The controller's step in a loop on memory it keeps (see the module docstring).

    Parameters
    ----------
    ctrl : WholeBodyController
        The controller (its tasks and limits are read at every step).
    q0 : TensorLike, shape (n,) or (B, n)
        The start posture (rad); (n,) is a batch of one.
    offsets : TensorLike, shape (2, 3) or (B, 2, 3)
        Tool offsets [left, right] (m), broadcast over the batch.
    alpha : float, optional
        The null-space step (default ``ctrl.nullspace_step``), 0 < α(1+κ) <= 1.
    limit_speed : bool, default True
        False skips the velocity limit (the position limits always hold).

    Raises
    ------
    ValueError
        Shapes that do not fit the robot, NaN/inf, a bad ``alpha``.
    TypeError
        ``ctrl`` not a ``WholeBodyController``.
    """

    def __init__(self, ctrl: WholeBodyController, q0: TensorLike, offsets: TensorLike, *,
                 alpha: float | None = None, limit_speed: bool = True) -> None:
        if not isinstance(ctrl, WholeBodyController):
            raise TypeError(f"ControlLoop needs a WholeBodyController, got {type(ctrl).__name__}")
        rb = ctrl.robot
        n = rb.dof
        q = robot_tensor(rb, q0, "q0")
        q = q[None] if q.ndim == 1 else q
        if q.ndim != 2 or q.shape[1] != n:
            raise ValueError(f"q0 must have shape ({n},) or (B, {n}), got {tuple(q.shape)}")
        B = q.shape[0]
        d = robot_tensor(rb, offsets, "offsets")
        if d.shape not in ((2, 3), (B, 2, 3)):
            raise ValueError(f"offsets must have shape (2, 3) or ({B}, 2, 3), got "
                             f"{tuple(d.shape)}")
        alpha = ctrl.nullspace_step if alpha is None else float(alpha)
        PostureTask.check_alpha(alpha, ctrl.settings.limit_gain)
        self._ctrl, self._alpha, self._limit_speed = ctrl, alpha, bool(limit_speed)
        self._q = q.detach().clone().contiguous()
        self._error = torch.zeros(B, dtype=rb.dtype, device=rb.device)
        self._dq = torch.zeros_like(self._q)
        self._offsets = d.detach().expand(B, 2, 3).clone().contiguous()
        self._x = torch.zeros_like(self._offsets)      # targets copied in (not plain tensors)
        self._result = Step(self._q, self._error, self._dq)
        self._B, self._shape = B, self._offsets.shape
        self._short = (2, 3) if B == 1 else None
        ns = ctrl.native
        self._native = ns if ns is not None and rb.dtype is _T64 else None
        if self._native is not None:
            self._entry = self._native.out_entry()
            self._tab, self._edits = 0, -1
            self._pq, self._pe, self._pdq = (t.data_ptr() for t in self._result)
            self._pd = self._offsets.data_ptr()

    # ------------------------------------------------------------------ the state
    @property
    def controller(self) -> WholeBodyController:
        """The controller stepped."""
        return self._ctrl

    @property
    def q(self) -> torch.Tensor:
        """(B, n) the joint angles, advanced in place by every step."""
        return self._q

    @property
    def error(self) -> torch.Tensor:
        """(B,) ``|x_d - x|`` of both tool tips before the last step (m; zeros before one)."""
        return self._error

    @property
    def dq(self) -> torch.Tensor:
        """(B, n) the last step taken (after limits; zeros before one)."""
        return self._dq

    @property
    def offsets(self) -> torch.Tensor:
        """(B, 2, 3) the tool offsets every step reads (write into it to change them)."""
        return self._offsets

    @property
    def result(self) -> Step:
        """``Step(q, error, dq)`` of the loop's tensors (what ``step`` returns)."""
        return self._result

    @property
    def alpha(self) -> float:
        """The null-space step of every step."""
        return self._alpha

    def reset(self, q0: TensorLike) -> None:
        """Set the joint angles to ``q0`` ((n,) or (B, n)); error and dq to zeros.

        Parameters
        ----------
        q0 : TensorLike
            The new posture (rad).

        Raises
        ------
        ValueError
            A shape that is not the loop's, NaN/inf.
        """
        q = robot_tensor(self._ctrl.robot, q0, "q0")
        if q.shape not in (self._q.shape, self._q.shape[1:]):
            raise ValueError(f"q0 must have shape {tuple(self._q.shape)}, got {tuple(q.shape)}")
        with torch.no_grad():
            self._q.copy_(q)
            self._error.zero_()
            self._dq.zero_()

    # ------------------------------------------------------------------ one step
    def step(self, targets: TensorLike, offsets: TensorLike | None = None) -> Step:
        """One controller step from ``q`` towards ``targets``; ``q`` advanced in place.

        Parameters
        ----------
        targets : TensorLike, shape (B, 2, 3) (or (2, 3) for B = 1)
            Tool-tip targets [left, right] (m, world).
        offsets : TensorLike, optional
            Tool offsets of this step, the shape of ``targets``; default ``loop.offsets``.

        Returns
        -------
        Step
            ``loop.result``: the loop's ``q`` (after the step), ``error`` (before it), ``dq``,
            overwritten by the next step.

        Raises
        ------
        ValueError
            A wrong shape, NaN/inf in targets or offsets (nothing changed), or ``q``, ``error``
            or ``dq`` made to require grad (the loop writes them in place).
        """
        q, e, dq = self._result
        if q.requires_grad or e.requires_grad or dq.requires_grad:
            raise ValueError("ControlLoop writes q, error and dq in place: they must not require "
                             "grad (clone them to differentiate)")
        ns = self._native
        if ns is None:      # the controller's own step (its torch route does not check NaN)
            x = self._copy_in(targets, self._x, "targets")
            d = self._offsets if offsets is None else self._copy_in(offsets, None, "offsets")
            self._ctrl.step(self._q, x, d, self._alpha, limit_speed=self._limit_speed,
                            out=self._result)
            return self._result
        x = targets
        if not (type(x) is _TENSOR and x.dtype is _T64 and x.is_cpu and not x.is_neg()
                and x.is_contiguous() and (x.shape == self._shape or x.shape == self._short)):
            x = self._copy_in(x, self._x, "targets")
        pd = self._pd
        if offsets is not None:
            d = offsets
            if not (type(d) is _TENSOR and d.dtype is _T64 and d.is_cpu and not d.is_neg()
                    and d.is_contiguous() and (d.shape == self._shape or d.shape == self._short)):
                d = self._copy_in(d, None, "offsets")
            pd = d.data_ptr()
        if self._edits != Task.edits:       # a task or the controller changed: read again
            self._tab, self._edits = ns.table_address(), Task.edits
        code = self._entry(self._tab, self._B, self._pq, x.data_ptr(), pd, self._pq, self._pe,
                           self._pdq, self._alpha, self._limit_speed)
        if code:
            ns.raise_for(code)
        mark_written(self._result)
        return self._result

    def _copy_in(self, v: TensorLike, buf: torch.Tensor | None, name: str) -> torch.Tensor:
        """``v`` checked (shape, finite) and as a C-contiguous tensor of the robot's dtype:
        written into ``buf`` when given, else a new tensor."""
        t = robot_tensor(self._ctrl.robot, v.detach() if isinstance(v, _TENSOR) else v, name)
        if t.shape != self._shape and t.shape != self._short:
            raise ValueError(f"{name} must have shape {tuple(self._shape)}"
                             + (" or (2, 3)" if self._short else "") + f", got {tuple(t.shape)}")
        t = t.resolve_neg().reshape(self._shape)
        if buf is None:
            return t.contiguous()
        buf.copy_(t)
        return buf

    def __reduce__(self):
        # the kernel writes this loop's tensors by address: a copy (deepcopy, pickle) is a new
        # loop on copies of them (and of the controller), never on these addresses
        return (_restore, (self._ctrl, self._q, self._error, self._dq, self._offsets,
                           self._alpha, self._limit_speed))

    def __repr__(self) -> str:
        return (f"ControlLoop(batch={self._B}, dof={self._q.shape[1]}, alpha={self._alpha:.4g}, "
                f"native={self._native is not None})")


def _restore(ctrl: WholeBodyController, q: torch.Tensor, error: torch.Tensor, dq: torch.Tensor,
             offsets: torch.Tensor, alpha: float, limit_speed: bool) -> ControlLoop:
    """A ``ControlLoop`` in the given state (``ControlLoop.__reduce__``)."""
    loop = ControlLoop(ctrl, q, offsets, alpha=alpha, limit_speed=limit_speed)
    with torch.no_grad():
        loop.error.copy_(error)
        loop.dq.copy_(dq)
    return loop
