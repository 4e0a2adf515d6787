"""Shared machinery of the online readouts (RLS, LMS, BPDC): one row at a time, no allocation.

``OnlineReadout`` keeps the augmented input ``x~ = [x, 1]`` (with a bias) and the error in
preallocated buffers and the weights as one ``(O, F + 1)`` matrix ``W~ = [W | b]``, whose
``weight``/``bias`` are views. Every row is one call of the native update
``torchrc.readouts.kernels.readout_update`` on numpy views of these buffers (the rule's code
and constants come from the subclass: ``rule``, ``constants``). A single row given as a tensor
(``partial_fit(x_t, d_t)``) goes through ``readout_update_at`` instead: four scalars, the
address of a table of the buffers' addresses (``RowLane``, rebuilt when a buffer or a constant
changed) and those of ``x_t``, ``d_t`` -- the same update.
"""

from __future__ import annotations

import numpy as np
import torch

from torchrc.errors import ReadoutError
from torchrc.readouts import kernels
from torchrc.readouts.base import Readout, as_rows
from torchrc.readouts.kernels import readout_update, readout_update_at
from torchrc.types import TensorLike

__all__ = ["OnlineReadout", "RowLane"]

_NONE2 = np.empty((0, 0))
_NONE1 = np.empty(0)


class RowLane:
    """The by-address route of one row of an ``OnlineReadout`` (``readout_update_at``): the
    int64 table of its buffers' addresses (layout ``kernels.TABLE``), rebuilt when a buffer was
    replaced or a constant changed. Never copied or pickled (a copy starts empty: its addresses
    would be the original's)."""

    __slots__ = ("entry", "f0", "floats", "keep", "key", "tab", "table")

    def __init__(self) -> None:
        self.key = self.entry = self.table = self.keep = None

    def __reduce__(self):
        return (RowLane, ())

    def call(self, ro: OnlineReadout, x: torch.Tensor, d: torch.Tensor) -> int | None:
        """One row of the prepared ``ro`` from ``x (F,)``, ``d (O,)`` when both are CPU
        tensors of its dtype and sizes, contiguous (read in place), else None (nothing done).

        Parameters
        ----------
        ro : OnlineReadout
            The readout (prepared).
        x : torch.Tensor
            ``(F,)`` state row.
        d : torch.Tensor
            The target, any shape with ``O`` entries.

        Returns
        -------
        int or None
            0 (updated), 1 (NaN/inf in x or d: nothing written), None (not this route: the
            caller takes the array route).
        """
        w, extra = ro.w_aug, ro.rule_tensors()
        if w is None:
            return None
        key = (w.data_ptr(), ro.rule_floats(), *(t.data_ptr() for t in extra))
        if key != self.key and not self._build(ro, w, extra, key):
            return None
        dt, t = ro.dtype, self.table
        if x.dtype is not dt or d.dtype is not dt or not x.is_cpu or not d.is_cpu \
                or x.shape[0] != t[8] or d.numel() != t[9] or not x.is_contiguous() \
                or not d.is_contiguous() or x.is_neg() or d.is_neg():  # fmt: skip
            return None
        return self.entry(self.tab, x.data_ptr(), d.data_ptr(), self.f0)

    def _build(self, ro, w, extra, key) -> bool:
        self.key = None
        arrays = [w, ro._x, ro._d, ro._e, *extra] if extra else [w, ro._x, ro._d, ro._e]
        if any(a.dtype is not ro.dtype or not a.is_contiguous() or not a.is_cpu for a in arrays):
            return False
        nP = extra[1].shape[0] if extra else 0
        self.floats = np.array(ro.rule_floats(), dtype=np.float64)
        empty = _NONE1.ctypes.data
        ptrs = [a.data_ptr() for a in arrays] + ([] if extra else [empty] * 3)
        O, F1 = w.shape
        self.table = np.array(ptrs + [self.floats.ctypes.data, F1 - int(ro.use_bias), O, F1, nP,
                                      ro.rule], dtype=np.int64)  # fmt: skip
        assert self.table.shape[0] == len(kernels.TABLE)
        kernels.ensure_helpers()
        self.keep = arrays
        self.f0 = ro._np[0].dtype.type(0.0)
        self.tab = int(self.table.ctypes.data)
        self.entry = readout_update_at.entry(self.tab, 0, 0, self.f0)
        self.key = key
        return True


class OnlineReadout(Readout):
    """Base of the online readouts (see the module docstring)."""

    #: The rule's code in ``readout_update`` (0 LMS, 1 BPDC, 2 RLS).
    rule: int = 0

    def __init__(self, bias: bool = True) -> None:
        super().__init__(bias)
        self.register_buffer("w_aug", None)
        self._x = self._e = None
        self._lane = RowLane()

    def prepare(self, n_features: int, n_outputs: int) -> None:
        """Create the weights (zeros) and buffers, once.

        Parameters
        ----------
        n_features : int
            ``F``, the width of a state row.
        n_outputs : int
            ``O``.

        Raises
        ------
        ReadoutError
            A later call with other sizes.
        """
        if self.w_aug is None:
            F1 = n_features + int(self.use_bias)
            self.w_aug = torch.zeros(n_outputs, F1, dtype=self.dtype)
            self.weight = self.w_aug[:, :n_features]
            self.bias = self.w_aug[:, n_features] if self.use_bias else None
            self._setup(F1, n_outputs)
        elif tuple(self.weight.shape) != (n_outputs, n_features):
            raise ReadoutError(f"this readout maps {self.weight.shape[1]} features to "
                               f"{self.weight.shape[0]} outputs, got {n_features} -> {n_outputs}")
        if self._x is None:
            F1 = self.w_aug.shape[1]
            self._x = torch.ones(F1, dtype=self.dtype)
            self._e = torch.empty(n_outputs, dtype=self.dtype)
            self._d = torch.empty(n_outputs, dtype=self.dtype)
            self._np = (self._x.numpy(), self._d.numpy(), self._e.numpy())

    _init = prepare  # the name Readout.forward's callers use

    def _setup(self, n_aug: int, n_outputs: int) -> None:
        """Allocate the rule's state (called once)."""

    def constants(self) -> tuple:
        """``(lr, eps, forgetting, P, pi, k)`` for the native update (numpy; empty arrays for
        the rules without a matrix)."""
        return (0.0, 0.0, 1.0, _NONE2, _NONE1, _NONE1)

    def rule_floats(self) -> tuple[float, float, float]:
        """``(lr, eps, forgetting)``: the float constants of the native update.

        Returns
        -------
        tuple[float, float, float]
            The first three entries of ``constants()``.
        """
        return (0.0, 0.0, 1.0)

    def rule_tensors(self) -> tuple:
        """The rule's state tensors ``(P, pi, k)`` (RLS), or ``()``.

        Returns
        -------
        tuple
            Tensors of the readout's dtype, or empty.
        """
        return ()

    def kernel_args(self) -> tuple:
        """``(w_aug, x~, d, e, rule, lr, eps, forgetting, P, pi, k)`` as numpy views (after
        ``prepare``): the arguments of ``readout_update``
        with ``x~``/``d`` the buffers to fill (``x~``'s last entry is the bias's 1)."""
        x, d, e = self._np
        return (self.w_aug.numpy(), x, d, e, self.rule) + self.constants()

    def _row(self, x: np.ndarray, d: np.ndarray, args: tuple) -> None:
        args[1][: x.shape[0]] = x
        args[2][:] = d
        readout_update(*args)

    def partial_fit(self, states: TensorLike, targets: TensorLike) -> OnlineReadout:
        """Update on one row, or on rows in order.

        Parameters
        ----------
        states : (F,) or (n, F)
            State rows.
        targets : (O,) or (n, O)
            Desired outputs.

        Returns
        -------
        OnlineReadout
            ``self``; ``error`` holds ``d - y`` of the last row before its update.

        Raises
        ------
        ReadoutError
            NaN/inf in a row (that row and the later ones are not learnt), or sizes other
            than the readout's.
        """
        if type(states) is torch.Tensor and type(targets) is torch.Tensor and states.ndim == 1 \
                and self._x is not None:  # one row by address: a few checks, one native call
            code = self._lane.call(self, states, targets)
            if code == 0:
                return self
            if code == 1:
                raise ReadoutError("states or targets contain NaN or inf")
        with torch.no_grad():
            return self._partial_fit(states, targets)

    def _partial_fit(self, states: TensorLike, targets: TensorLike) -> OnlineReadout:
        if isinstance(states, torch.Tensor) and states.ndim == 1:
            x = states.detach().to(self.dtype).resolve_neg().numpy()
            d = (targets.detach() if isinstance(targets, torch.Tensor)
                 else torch.as_tensor(targets)).to(self.dtype).reshape(-1).resolve_neg().numpy()
            if not (np.isfinite(x).all() and np.isfinite(d).all()):
                raise ReadoutError("states or targets contain NaN or inf")
            self.prepare(x.shape[0], d.shape[0])
            self._row(x, d, self.kernel_args())
            return self
        x, d = as_rows(states, targets)
        x, d = x.to(self.dtype).numpy(), d.to(self.dtype).numpy()
        self.prepare(x.shape[1], d.shape[1])
        args = self.kernel_args()
        for t in range(x.shape[0]):
            self._row(x[t], d[t], args)
        return self

    def fit(self, states: TensorLike, targets: TensorLike, washout: int = 0,
            epochs: int = 1) -> OnlineReadout:  # fmt: skip
        """Online passes over a series (each sequence in time order).

        Parameters
        ----------
        states : (T, F) or (T, B, F)
            Reservoir states, time first.
        targets : (T, O) or (T, B, O)
            Desired outputs.
        washout : int
            Steps dropped at the start of every sequence.
        epochs : int
            Passes over the data (>= 1).

        Returns
        -------
        OnlineReadout
            ``self``, updated.
        """
        if epochs < 1:
            raise ReadoutError(f"epochs must be >= 1, got {epochs}")
        x, d = as_rows(states, targets, washout)
        for _ in range(epochs):
            self.partial_fit(x, d)
        return self

    @property
    def error(self) -> torch.Tensor | None:
        """``d - y`` of the last row, before its update."""
        return self._e
