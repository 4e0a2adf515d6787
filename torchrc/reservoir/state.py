"""Dynamic state of a reservoir and the trace of its last step (what BPDC and IP read).

Shapes: ``K`` networks, ``B`` state copies per network, ``O`` outputs, ``M`` reservoir neurons,
``P = R + O + M`` presynaptic units.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["ReservoirState", "StepTrace", "row_major"]


class ReservoirState:
    """Mutable dynamic state of a ``Reservoir`` (not in its state_dict).

    Attributes
    ----------
    x_out : (K, B, O) or None
        Output activations ``x_O(k) = q_hat(k)`` (linear neurons: also their activity).
    x_res, y_res : (K, B, M) or None
        Reservoir net inputs ``x(k)`` and activities ``f(x(k))``, eq. (4).
    err : (K, B, O) or None
        ``e(k) = x_O(k) - d(k)`` of the last step with a target.
    result : torchrc.reservoir.native.Result or None
        After a step of the compiled kernel: its result arrays, which then hold ``x_out``,
        ``x_res``, ``y_res`` and ``err`` (the tensors are made on first access; the next kernel
        step reads the arrays, so a step makes no tensors nobody asked for). Assigning any of
        the four attributes turns the state back into plain tensors.
    trace : StepTrace or None
        What the last step recorded (``Reservoir.last_step``).
    index : int
        Running step counter (for diagnostics; monotonic).
    """

    __slots__ = ("_err", "_x_out", "_x_res", "_y_res", "index", "result", "trace")

    def __init__(self) -> None:
        self._x_out = self._x_res = self._y_res = self._err = self.trace = self.result = None
        self.index = 0

    def _materialise(self) -> None:
        r = self.result
        if r is not None:
            self._x_out, self._x_res, self._y_res, self._err = r.out, r.x_res, r.y_res, r.err
            self.result = None

    @property
    def x_out(self) -> torch.Tensor | None:
        """Output activations ``x_O(k)`` (K, B, O), or None before the first reset."""
        return self._x_out if self.result is None else self.result.out

    @x_out.setter
    def x_out(self, value: torch.Tensor | None) -> None:
        self._materialise()
        self._x_out = value

    @property
    def x_res(self) -> torch.Tensor | None:
        """Reservoir net inputs ``x(k)`` (K, B, M), or None before the first reset."""
        return self._x_res if self.result is None else self.result.x_res

    @x_res.setter
    def x_res(self, value: torch.Tensor | None) -> None:
        self._materialise()
        self._x_res = value

    @property
    def y_res(self) -> torch.Tensor | None:
        """Reservoir activities ``f(x(k))`` (K, B, M), or None before the first reset."""
        return self._y_res if self.result is None else self.result.y_res

    @y_res.setter
    def y_res(self, value: torch.Tensor | None) -> None:
        self._materialise()
        self._y_res = value

    @property
    def err(self) -> torch.Tensor | None:
        """``e(k) = x_O(k) - d(k)`` (K, B, O) of the last step, None if it had no target."""
        return self._err if self.result is None else self.result.err

    @err.setter
    def err(self, value: torch.Tensor | None) -> None:
        self._materialise()
        self._err = value

    def error_source(self) -> Any:
        """``e(k)`` as the next step's trace keeps it.

        Returns
        -------
        Result, torch.Tensor or None
            The kernel's ``Result`` holding it (its tensor is
            made only if somebody reads ``err_prev``), a (K, B, O) tensor, or None.
        """
        r = self.result
        if r is None:
            return self._err
        return r if r.err_np is not None else None

    def set_torch(self, out: torch.Tensor, x_res: torch.Tensor, y_res: torch.Tensor,
                  err: torch.Tensor | None) -> None:  # fmt: skip
        """Record a PyTorch step's new state (drops any kernel result buffer).

        Parameters
        ----------
        out : (K, B, O)
            ``x_O(k+1)``.
        x_res, y_res : (K, B, M)
            ``x(k+1)`` and ``f(x(k+1))``.
        err : (K, B, O) or None
            ``e(k+1)``, None without a target.
        """
        self._x_out, self._err, self.result, self._x_res, self._y_res = out, err, None, x_res, y_res

    def set_kernel(self, result: Any) -> None:
        """Record a kernel step's new state.

        Parameters
        ----------
        result : torchrc.reservoir.native.Result
            The step's result arrays; they hold the state from now on.
        """
        self.result = result
        self._x_out = self._x_res = self._y_res = self._err = None


    def record_kernel(self, result: Any) -> StepTrace:
        """Make the kernel step ``result`` the state and its trace (``index`` + 1; the trace's
        ``err_prev`` is the previous step's error, as ``error_source``).

        Parameters
        ----------
        result : torchrc.reservoir.native.Result
            The step's result arrays; they hold the state from now on.

        Returns
        -------
        StepTrace
            The new trace (also ``self.trace``).
        """
        r = self.result
        src = self._err if r is None else (r if r.err_np is not None else None)
        self.index = i = self.index + 1
        self.trace = tr = StepTrace(None, None, None, None, None, src, i, result)
        self.result = result
        self._x_out = self._x_res = self._y_res = self._err = None
        return tr


class StepTrace:
    """What one step of ``Reservoir`` recorded for the non-gradient
    optimizers (``Reservoir.last_step``).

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

    ``pre``, ``out``, ``x_res``, ``y_res``, ``err`` and ``err_prev`` of a compiled-kernel step
    are tensors on its result arrays, made on first access.
    """

    __slots__ = ("_err", "_err_prev", "_out", "_pre", "_result", "_x_res", "_y_res", "index")

    def __init__(self, pre: torch.Tensor | None, out: torch.Tensor | None,
                 x_res: torch.Tensor | None, y_res: torch.Tensor | None,
                 err: torch.Tensor | None, err_prev: Any, index: int,
                 result: Any = None) -> None:  # fmt: skip
        self._pre, self._out, self._x_res, self._y_res = pre, out, x_res, y_res
        self._err, self._err_prev, self.index, self._result = err, err_prev, index, result

    @property
    def pre(self) -> torch.Tensor:
        """``z(k)`` (K, B, P), the presynaptic vector of the step."""
        return self._pre if self._result is None else self._result.z

    @property
    def out(self) -> torch.Tensor:
        """``x_O(k+1)`` (K, B, O), the new outputs."""
        return self._out if self._result is None else self._result.out

    @property
    def x_res(self) -> torch.Tensor:
        """``x(k+1)`` (K, B, M), the new reservoir net inputs."""
        return self._x_res if self._result is None else self._result.x_res

    @property
    def y_res(self) -> torch.Tensor:
        """``f(x(k+1))`` (K, B, M), the new reservoir activities."""
        return self._y_res if self._result is None else self._result.y_res

    @property
    def err(self) -> torch.Tensor | None:
        """``e(k+1)`` (K, B, O), or None for a step without target."""
        if self._err is None and self._result is not None:
            return self._result.err
        return self._err

    @err.setter
    def err(self, value: torch.Tensor | None) -> None:
        self._err = value

    @property
    def err_prev(self) -> torch.Tensor | None:
        """``e(k)`` (K, B, O) of the previous step, or None."""
        e = self._err_prev
        return e if e is None or isinstance(e, torch.Tensor) else e.err

    def refers_to(self, obj: Any) -> int:
        """How many references to ``obj`` this trace holds as its kernel ``Result`` or as the
        source of ``err_prev`` (0, 1 or 2): what a caller that reuses result buffers discounts.

        Parameters
        ----------
        obj : Any
            Typically a ``torchrc.reservoir.native.Result``.

        Returns
        -------
        int
            The number of those references.
        """
        return (self._result is obj) + (self._err_prev is obj)

    def has_err(self) -> bool:
        """Whether the step has a target (``err`` is not None), without making a tensor."""
        return self._err is not None or (self._result is not None and
                                         self._result.err_np is not None)

    def err_arrays(self) -> tuple[np.ndarray, np.ndarray | None]:
        """``(err, err_prev)`` as C-contiguous numpy arrays: what the native rules read.

        Only for a kernel step with a target, on CPU.

        Returns
        -------
        err : (K, B, O) ndarray
        err_prev : (K, B, O) ndarray or None
            None when the step has no ``e(k)``.
        """
        e = self._err
        e = self._result.err_np if e is None else e.contiguous().numpy()
        p = self._err_prev
        if p is not None:
            p = p.contiguous().numpy() if isinstance(p, torch.Tensor) else p.err_np
        return e, p

    @property
    def result(self) -> Any:
        """The native kernel's ``Result`` of this step, or None
        (a PyTorch step): the learning rules' native route reads it directly."""
        return self._result

    def __repr__(self) -> str:
        return f"StepTrace(index={self.index}, K, B = {tuple(self.out.shape[:2])})"


def row_major(t: torch.Tensor) -> torch.Tensor:
    """``t`` if its rows are evenly strided with unit last stride, else a contiguous copy.

    Parameters
    ----------
    t : (K, B, W) tensor

    Returns
    -------
    torch.Tensor
        ``t`` itself or its copy (K, B, W).
    """
    if t.stride(2) == 1 and t.stride(0) == t.shape[1] * t.stride(1):
        return t
    return t.contiguous()
