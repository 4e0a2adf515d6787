"""Dynamic state of a reservoir and the trace of its last step (what BPDC and IP read).

Shapes: ``K`` networks, ``B`` state copies per network, ``O`` outputs, ``M`` reservoir neurons,
``P = R + O + M`` presynaptic units.
"""

from __future__ import annotations

import torch

__all__ = ["ReservoirState", "StepTrace", "row_major"]


class ReservoirState:
    """Mutable dynamic state of a :class:`~torchrc.reservoir.Reservoir` (not in its state_dict).

    Attributes
    ----------
    x_out : (K, B, O) or None
        Output activations ``x_O(k) = q_hat(k)`` (linear neurons: also their activity).
    x_res, y_res : (K, B, M) or None
        Reservoir net inputs ``x(k)`` and activities ``f(x(k))``, eq. (4). After a step of the
        compiled kernel they are views of its result buffer, made on first access (``result``, a
        :class:`torchrc.reservoir.native.Result`; the next kernel step reads ``y_res`` straight
        from it, so a step makes no views it does not need).
    err : (K, B, O) or None
        ``e(k) = x_O(k) - d(k)`` of the last step with a target.
    trace : StepTrace or None
        What the last step recorded (``Reservoir.last_step``).
    index : int
        Running step counter (for diagnostics; monotonic).
    """

    __slots__ = ("_x_res", "_y_res", "err", "index", "result", "trace", "x_out")

    def __init__(self) -> None:
        self.x_out = self._x_res = self._y_res = self.err = self.trace = self.result = None
        self.index = 0

    def _materialise(self) -> None:
        if self.result is not None:
            self._x_res, self._y_res, self.result = self.result.x_res, self.result.y_res, None

    @property
    def x_res(self):
        return self._x_res if self.result is None else self.result.x_res

    @x_res.setter
    def x_res(self, value) -> None:
        self._materialise()
        self._x_res = value

    @property
    def y_res(self):
        return self._y_res if self.result is None else self.result.y_res

    @y_res.setter
    def y_res(self, value) -> None:
        self._materialise()
        self._y_res = value

    def set_torch(self, out, x_res, y_res, err) -> None:
        """Record a PyTorch step's new state (drops any kernel result buffer)."""
        self.x_out, self.err, self.result, self._x_res, self._y_res = out, err, None, x_res, y_res


class StepTrace:
    """What one step of :class:`~torchrc.reservoir.Reservoir` recorded for the non-gradient
    optimizers (:attr:`Reservoir.last_step <torchrc.reservoir.Reservoir.last_step>`).

    All tensors have a leading network dimension ``K`` and batch dimension ``B``.

    Attributes
    ----------
    pre : (K, B, P)
        presynaptic vector ``z(k) = [u_enc(k), y(k)]`` that produced this step (``P = R + N``).
    out : (K, B, O)
        new output activations ``x_O(k+1) = q_hat(k+1)``.
    x_res : (K, B, M)
        new reservoir net inputs ``x(k+1)`` (before gain and bias).
    y_res : (K, B, M)
        new reservoir activities ``f(x(k+1))``, eq. (4).
    err : (K, B, O) or None
        ``e(k+1) = x_O(k+1) - d(k+1)``; None when the step had no target.
    err_prev : (K, B, O) or None
        ``e(k)`` recorded by the previous step; None after a reset or a step without target
        (and for the last step of a cycle run by the fused kernel, whose update is already
        applied).
    index : int
        running step counter of the module (for diagnostics).

    ``pre``, ``x_res`` and ``y_res`` of a compiled-kernel step are views of its result buffer,
    made on first access.
    """

    __slots__ = ("_pre", "_result", "_x_res", "_y_res", "err", "err_prev", "index", "out")

    def __init__(self, pre, out, x_res, y_res, err, err_prev, index: int, result=None) -> None:
        self._pre, self.out, self._x_res, self._y_res = pre, out, x_res, y_res
        self.err, self.err_prev, self.index, self._result = err, err_prev, index, result

    @property
    def pre(self) -> torch.Tensor:
        return self._pre if self._result is None else self._result.z

    @property
    def x_res(self) -> torch.Tensor:
        return self._x_res if self._result is None else self._result.x_res

    @property
    def y_res(self) -> torch.Tensor:
        return self._y_res if self._result is None else self._result.y_res

    @property
    def result(self):
        """The native kernel's :class:`~torchrc.reservoir.native.Result` of this step, or None
        (a PyTorch step): the learning rules' native route reads it directly."""
        return self._result

    def __repr__(self) -> str:
        return f"StepTrace(index={self.index}, K, B = {tuple(self.out.shape[:2])})"


def row_major(t: torch.Tensor) -> torch.Tensor:
    """``t`` (K, B, W) if its rows are evenly strided with unit last stride, else a copy."""
    if t.stride(2) == 1 and t.stride(0) == t.shape[1] * t.stride(1):
        return t
    return t.contiguous()
