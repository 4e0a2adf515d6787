"""A native feed-forward guess for one query: the MLP's forward pass in one compiled call.

At batch 1 torch's per-operation and module-call overhead is far larger than an MLP's few
ten thousand multiply-adds, so ``HybridIK`` asks a model with a native forward (the MLP
baseline, ``torchrc.baselines.mlp.MLPIK``) through it in ``HybridIK.solve`` and
``HybridIK.step``. The forward is the model's own (layers ``l = 1..L``, activation σ of the
model; the last layer linear)::

    h_0 = (u - u_mean) / u_std                      u = [d_left, d_right, x_left, x_right] (12,)
    h_l = σ(W_l h_{l-1} + b_l)                      l < L
    q   = q_mean + q_std ⊙ (W_L h_{L-1} + b_L)      (n,)

computed in the model's dtype from its parameters, read live (numpy views of its tensors; a
tensor moved to new storage, e.g. by ``model.double()``, is re-read). Equal to the torch forward
to float rounding (``tests/test_hybrid_guess.py``). ``HybridIK.solve`` / ``HybridIK.step``
run the guess and its refinement in ONE native call (``guess_refine_kernel``,
``MLPGuess.refine_one``). ``HybridIK.track`` keeps the torch forward (the evaluation sweeps'
numbers stay those of the torch model).
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING

import numpy as np
import torch

from torchrc.jit import address_intrinsic, njit, numba
from torchrc.robot.native_step import ensure_pointers, pair_at, refine_one_kernel, table_views

if TYPE_CHECKING:
    from torchrc.hybrid.reservoir_guess import ReservoirGuess
    from torchrc.robot.native_step import NativeStep

__all__ = ["MLP_TABLE", "MLPGuess", "guess_refine_kernel", "guess_refine_ptr_kernel",
           "mlp_kernel", "native_guess"]

#: activation module class name -> kernel code
ACTIVATIONS = {"Identity": 0, "Tanh": 1, "ReLU": 2, "GELU": 3, "SiLU": 4}


@njit
def _act(s, code):
    if code == 1:
        return np.tanh(s)
    if code == 2:
        return s if s > 0.0 else 0.0
    if code == 3:
        return 0.5 * s * (1.0 + math.erf(s / math.sqrt(2.0)))
    if code == 4:
        return s / (1.0 + np.exp(-s))
    return s


#: layers with at most this many weights are multiplied in a loop (a BLAS call costs more)
SMALL_LAYER = 1024


@njit
def _matvec(W, h):
    """W (m, k) @ h (k,) for a small layer: four rows at a time, each row summed in order."""
    m, k = W.shape
    out = np.zeros(m, W.dtype)
    i = 0
    while i + 4 <= m:
        a0 = a1 = a2 = a3 = out[i]          # zero in W's dtype
        for j in range(k):
            v = h[j]
            a0 += W[i, j] * v
            a1 += W[i + 1, j] * v
            a2 += W[i + 2, j] * v
            a3 += W[i + 3, j] * v
        out[i], out[i + 1], out[i + 2], out[i + 3] = a0, a1, a2, a3
        i += 4
    for r in range(i, m):
        a = out[r]
        for j in range(k):
            a += W[r, j] * h[j]
        out[r] = a
    return out


#: layout of the MLP's parameter table (``MLPGuess``): int64 [L layers, activation code, n,
#: addresses of u_mean (12,), u_std (12,), q_mean (n,), q_std (n,), then per layer l the
#: addresses of W_l (m, k) and b_l (m,) and m, k]; all arrays of one dtype, C-contiguous
MLP_TABLE = ("L", "act", "n", "u_mean", "u_std", "q_mean", "q_std", "W_l, b_l, m_l, k_l ...")

# numba's carray and torchrc.jit.address_intrinsic: set by ensure_pointers() before the first
# compile of a kernel here
_carray = _address = None


def _pointers() -> None:
    global _carray, _address
    if _address is None:
        ensure_pointers()
        nb = numba()
        _carray, _address = nb.carray, address_intrinsic()


@njit
def _vec(mtab, k, like, size):
    """The (size,) array of ``like``'s dtype at the address ``mtab[k]``."""
    return _carray(_address(mtab[k], like), (size,))


@njit
def mlp_kernel(mtab, like, x, d, q_out):
    """The forward pass above for targets x (2, 3), offsets d (2, 3) float64 -> q_out (n,)
    float64; the model's parameters by the table ``mtab`` (layout ``MLP_TABLE``), of the dtype
    of ``like`` (a scalar: float32 or float64), computed in that dtype (small layers in a loop,
    larger ones by BLAS). Returns 1 / 2 if x / d holds NaN or inf (nothing computed), 3 if q is
    not finite, else 0."""
    for i in range(6):
        if not np.isfinite(x[i // 3, i % 3]):
            return 1
    for i in range(6):
        if not np.isfinite(d[i // 3, i % 3]):
            return 2
    L, act, n = mtab[0], mtab[1], mtab[2]
    u_mean, u_std = _vec(mtab, 3, like, 12), _vec(mtab, 4, like, 12)
    q_mean, q_std = _vec(mtab, 5, like, n), _vec(mtab, 6, like, n)
    h = np.empty_like(u_mean)
    for i in range(6):
        h[i] = (d[i // 3, i % 3] - u_mean[i]) / u_std[i]
        h[6 + i] = (x[i // 3, i % 3] - u_mean[6 + i]) / u_std[6 + i]
    for layer in range(L):
        o = 7 + 4 * layer
        m, k = mtab[o + 2], mtab[o + 3]
        W = _carray(_address(mtab[o], like), (m, k))
        h = _matvec(W, h) if m * k <= SMALL_LAYER else np.dot(W, h)
        bias = _vec(mtab, o + 1, like, m)
        for j in range(m):
            s = h[j] + bias[j]
            h[j] = _act(s, act) if layer + 1 < L else s
    ok = True
    for j in range(q_out.shape[0]):
        q_out[j] = q_mean[j] + q_std[j] * h[j]
        ok = ok and np.isfinite(q_out[j])
    return 0 if ok else 3


@njit
def guess_refine_kernel(mtab, like, x, d, prev, t, p, steps, tol, alpha, limit_speed, restarts,
                        restart_every, q_out, info):
    """The guess (``mlp_kernel``) and its refinement in one call: the refinement
    (``torchrc.robot.native_step.refine_one_kernel``, tree ``t``, step parameters ``p``)
    starts from the closer of the guess and ``prev`` (n,) (the last solution; (0,): none)
    -> q_out (n,), info (n + 3,). Returns 0, 10 + the guess's code, or the refinement's."""
    n = q_out.shape[0]
    q0 = np.empty(n + prev.shape[0])
    rc = mlp_kernel(mtab, like, x, d, q0[:n])
    if rc:
        return 10 + rc
    q0[n:] = prev
    return refine_one_kernel(t, p, q0, x, d, steps, tol, alpha, limit_speed, restarts,
                             restart_every, q_out, info)


@njit
def guess_refine_ptr_kernel(mtab, like, x, d, prev, tab, damping, error_damping, eps, gain, gaze,
                            gaze_node, gaze_step, steps, tol, alpha, limit_speed, restarts,
                            restart_every, q_out, info):
    """``guess_refine_kernel`` with the targets x, offsets d (2, 3) by address and the tree and
    step parameters by the controller's address table (``NativeStep.table``: ``tab`` and the
    scalars after it)."""
    t, p = table_views(tab, damping, error_damping, eps, gain, gaze, gaze_node, gaze_step)
    return guess_refine_kernel(mtab, like, pair_at(x), pair_at(d), prev, t, p, steps, tol,
                               alpha, limit_speed, restarts, restart_every, q_out, info)


class MLPGuess:
    """The native forward of an MLP model (see the module docstring).

    Parameters
    ----------
    model : torch.nn.Module
        A model whose ``net`` is ``nn.Sequential(Linear, σ, ..., Linear)`` and whose forward is
        ``q_mean + q_std * net((u - u_mean) / u_std)``.
    """

    #: a feed-forward answer, not a cold start (``torchrc.hybrid.reservoir_guess``)
    cold = False

    def __init__(self, model: torch.nn.Module) -> None:
        self.model = model
        net = model.net
        linears = [m for m in net if isinstance(m, torch.nn.Linear)]
        acts = {type(m).__name__ for m in net if not isinstance(m, torch.nn.Linear)}
        if not linears or len(acts) > 1 or not acts <= set(ACTIVATIONS) \
                or len(net) != 2 * len(linears) - 1 or not isinstance(net[-1], torch.nn.Linear):
            raise ValueError("MLPGuess needs net = Sequential(Linear, activation, ..., Linear)")
        self.act = ACTIVATIONS[acts.pop()] if acts else 0
        self.tensors = [model.u_mean, model.u_std, model.q_mean, model.q_std] + [
            t for lin in linears for t in (lin.weight, lin.bias)]
        self.n = linears[-1].out_features
        self._ptrs: tuple = ()
        self._views: list = []
        self._args: tuple = ()
        self._entry = self._fused = self._fused_ptr = None

    def __getstate__(self) -> dict:
        """A copy's or pickle's state: the address table and compiled entries dropped (they
        point at this guess's memory and do not pickle; a copy reads its own at its first call).

        Returns
        -------
        dict
            The attributes, without the cached table and entries.
        """
        return {**self.__dict__, "_ptrs": (), "_views": [], "_args": (), "_entry": None,
                "_fused": None, "_fused_ptr": None}

    def _read(self) -> tuple:
        """``(table, like)``, the kernels' view of the model: the parameter table (layout
        ``MLP_TABLE``) of numpy views of the model's tensors (kept alive here) and a scalar of
        their dtype; re-made when a tensor moved to new storage."""
        ptrs = tuple(map(_DATA_PTR, self.tensors))
        if ptrs != self._ptrs:
            views = [t.detach().numpy() for t in self.tensors]
            if len({v.dtype for v in views}) != 1 or not all(v.flags.c_contiguous for v in views):
                views = [np.ascontiguousarray(v, np.float64) for v in views]
            layers = [(views[k].ctypes.data, views[k + 1].ctypes.data, *views[k].shape)
                      for k in range(4, len(views), 2)]
            tab = np.array([len(layers), self.act, self.n, *(v.ctypes.data for v in views[:4]),
                            *(a for layer in layers for a in layer)], np.int64)
            self._views = views
            self._args = (tab, views[0].dtype.type(0))
            self._ptrs, self._entry, self._fused, self._fused_ptr = ptrs, None, None, None
            _pointers()
        return self._args

    def __call__(self, x: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Targets x (2, 3), offsets d (2, 3) float64 -> the guess q (n,) float64.

        Raises
        ------
        ValueError
            x or d holds NaN or inf.
        FloatingPointError
            The network's answer is not finite.
        """
        mtab, like = self._read()
        q = np.empty(self.n)
        if self._entry is None:
            self._entry = mlp_kernel.entry(mtab, like, x, d, q)
        rc = self._entry(mtab, like, x, d, q)
        if rc == 3:
            raise FloatingPointError("the model's answer is not finite")
        if rc:
            raise ValueError(f"{('targets', 'offsets')[rc - 1]} contains NaN or inf")
        return q

    def refine_one(self, native: NativeStep, prev: np.ndarray, x: np.ndarray, d: np.ndarray,
                   steps: int, tol: float, alpha: float, limit_speed: bool,
                   restarts: np.ndarray, restart_every: int, q: np.ndarray,
                   info: np.ndarray) -> None:
        """The guess and ``native.refine_one`` from it in ONE native call
        (``guess_refine_kernel``).

        Parameters
        ----------
        native : torchrc.robot.native_step.NativeStep
            The controller's native route (its tree and live step parameters).
        prev : numpy.ndarray, shape (n,) or (0,)
            The last solution (a second candidate start), or none.
        x, d : numpy.ndarray, shape (2, 3)
            Targets and offsets, C-contiguous float64.
        steps, tol, alpha, limit_speed, restarts, restart_every
            As ``NativeStep.refine_one``.
        q : numpy.ndarray, shape (n,)
            Receives the refined joint angles.
        info : numpy.ndarray, shape (n + 3,)
            Receives [steps taken, per-hand residual (2,), the refined q].

        Raises
        ------
        ValueError
            x or d holds NaN or inf.
        FloatingPointError
            The network's answer is not finite.
        """
        mtab, like = self._read()
        args = (mtab, like, x, d, prev, native.tree.arrays, native.params(), steps, tol, alpha,
                limit_speed, restarts, restart_every, q, info)
        fn = self._fused
        if fn is None:     # typed once from canonical types (later calls convert the same way)
            fn = self._fused = guess_refine_kernel.entry(
                *args[:7], int(steps), float(tol), float(alpha), bool(limit_speed), restarts,
                int(restart_every), q, info)
        rc = fn(*args)
        if rc:
            _raise_fused(rc)

    def refine_one_ptr(self, native: NativeStep, prev: np.ndarray, x: int, d: int, steps: int,
                       tol: float, alpha: float, limit_speed: bool, restarts: np.ndarray,
                       restart_every: int, q: np.ndarray, info: np.ndarray) -> None:
        """``refine_one`` with the targets and offsets by address (``guess_refine_ptr_kernel``).

        Parameters
        ----------
        native : torchrc.robot.native_step.NativeStep
            The controller's native route (its address table, read live).
        prev : numpy.ndarray, shape (n,) or (0,)
            The last solution (a second candidate start), or none.
        x, d : int
            Addresses (``torchrc.robot.native_step.pair_addresses``) of the (2, 3) targets and
            offsets, C-contiguous float64 memory kept alive by the caller for the call.
        steps, tol, alpha, limit_speed, restarts, restart_every, q, info
            As ``refine_one``.

        Raises
        ------
        ValueError
            The targets or offsets hold NaN or inf.
        FloatingPointError
            The network's answer is not finite.
        """
        mtab, like = self._read()
        head = native.table()
        fn = self._fused_ptr
        if fn is None:     # typed once from canonical types (later calls convert the same way)
            fn = self._fused_ptr = guess_refine_ptr_kernel.entry(
                mtab, like, int(x), int(d), prev, *head, int(steps), float(tol), float(alpha),
                bool(limit_speed), restarts, int(restart_every), q, info)
        rc = fn(mtab, like, x, d, prev, *head, steps, tol, alpha, limit_speed, restarts,
                restart_every, q, info)
        if rc:
            _raise_fused(rc)


_DATA_PTR = torch.Tensor.data_ptr
#: ``guess_refine_kernel``'s return codes -> the input with NaN or inf
_FUSED_CODES = {1: "q", 2: "targets", 3: "offsets", 11: "targets", 12: "offsets"}


def _raise_fused(rc: int) -> None:
    """The error of a non-zero ``guess_refine_kernel`` / ``guess_refine_ptr_kernel`` code."""
    if rc == 13:
        raise FloatingPointError("the model's answer is not finite")
    raise ValueError(f"{_FUSED_CODES[rc]} contains NaN or inf")


def native_guess(model: object, settle_steps: int | None = None) -> MLPGuess | ReservoirGuess | None:
    """The native forward of ``model`` (an MLP baseline in eval mode on the CPU, or the
    reservoir model with a native route: ``torchrc.hybrid.reservoir_guess``), else None.

    Parameters
    ----------
    model : object
        Any model of the protocol.
    settle_steps : int, optional
        The reservoir model's settling steps for the guess (``ReservoirGuess``; default the
        model's own); ignored for feed-forward models.

    Returns
    -------
    MLPGuess, ReservoirGuess or None
        None where the model has no native forward (then ``HybridIK`` asks it through
        torch).
    """
    rik = sys.modules.get("torchrc.models.reservoir_ik")  # the reservoir model: settle + query
    if rik is not None and type(model) is rik.ReservoirIK and not model.training:
        from torchrc.hybrid.reservoir_guess import ReservoirGuess

        return ReservoirGuess(model, settle_steps) if model.reservoir.fused_plan() is not None \
            else None
    mlp = sys.modules.get("torchrc.baselines.mlp")
    if mlp is None or not isinstance(model, mlp.MLPIK):
        return None
    cls = type(model)
    if cls.forward is not mlp.MLPIK.forward or cls.predict_u is not mlp.MLPIK.predict_u:
        return None       # a subclass with its own forward: ask it through torch
    if model.u_mean.device.type != "cpu":
        return None
    return MLPGuess(model)
