"""The robot's optional compiled kernels: the tree's forward kinematics and the controller step.

At batch 1 the numpy route (:class:`torchrc.robot.tree_numpy.NumpyTree`) is ~30 small array
operations, each a microsecond of interpreter overhead for a few dozen multiply-adds. This module
evaluates the same tree (the same nodes, constants and equations, ``kernel.c``, package data
next to this file) in one C call: the forward kinematics of every node, both tool tips and the
(6, n) tool-tip Jacobian (:class:`NativeTree`). On top of it, :class:`NativeStep` is one step of
the whole-body controller in one C call — the numpy route of :mod:`torchrc.robot.fast_step`
(the same equations, in the same order) without its ~60 array operations. The library is built on first use by the system C compiler, cached and
verified by :mod:`torchrc.build` (a private cache folder, SHA-256 checked before loading), and
called through ``ctypes``. Float64 only; results equal the numpy and torch routes to float
rounding (FMA, summation order, Cholesky instead of LU), tested in ``tests/test_fast_step.py``.

Control: ``TORCHRC_NATIVE=0`` disables it (numpy route), like the reservoir's kernel; without a
working compiler or a trusted cache :func:`load` returns None (a warning says why, once) and the
numpy route runs.
"""

from __future__ import annotations

import ctypes
import os
import threading
import warnings
from pathlib import Path

import numpy as np

from torchrc.build import compile_library, dlopen

__all__ = ["NativeStep", "NativeTree", "load"]

_SOURCE = Path(__file__).with_name("kernel.c")
_lib = None
_tried = False
_fds: list[int] = []      # descriptors of the loaded library (see torchrc.build.dlopen)
_lock = threading.Lock()


def load():
    """The compiled library, building it on first use; None when disabled or unavailable."""
    global _lib, _tried
    if os.environ.get("TORCHRC_NATIVE", "1") == "0":
        return None
    with _lock:
        if _tried:
            return _lib
        _tried = True
        try:
            path, fd = compile_library(_SOURCE, "tree", variants=(([], ["-lm"]),))
            _fds.append(fd)
            lib = dlopen(path, fd)
            vp, i64 = ctypes.c_void_p, ctypes.c_int64
            lib.tree_fk.argtypes = [vp, i64, vp, vp, vp, i64]
            lib.tree_fk.restype = ctypes.c_int
            lib.ctrl_step.argtypes = [vp, vp, i64, vp, vp, vp, ctypes.c_double, i64, vp, vp, vp,
                                      vp]
            lib.ctrl_step.restype = ctypes.c_int
            _lib = lib
        except (OSError, RuntimeError) as exc:  # CacheError is a RuntimeError
            warnings.warn(f"torchrc.robot.native: compiled kernel unavailable ({exc}); "
                          "using numpy", RuntimeWarning, stacklevel=3)
        return _lib


def reset() -> None:
    """Forget the loaded library: the next :func:`load` checks the cache again (for tests)."""
    global _lib, _tried
    with _lock:
        _lib, _tried = None, False


def _addr(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


class _Tree(ctypes.Structure):
    _fields_ = [("M", ctypes.c_int64), ("N", ctypes.c_int64), ("E", ctypes.c_int64),
                ("n", ctypes.c_int64)] + [
        (k, ctypes.c_void_p) for k in ("src", "kc", "basis", "par", "axes", "rev", "pris",
                                       "colmap")]


class NativeTree:
    """The compiled evaluation of a ``NumpyTree``'s constants (float64).

    Parameters: the numpy route's arrays — ``src`` (M,), ``affine`` ((M, 1), (M, 1)) or None,
    ``basis`` (M, 4, 16), ``parent`` (M,) (the first jump), ``axes`` (N, 3), ``rev_mask``,
    ``pris_mask`` (2, N) or None, ``colmap`` (N, n); ``N`` moving nodes, ``E`` output frames.
    """

    def __init__(self, lib, *, src, affine, basis, parent, axes, rev_mask, pris_mask, colmap,
                 N: int, E: int) -> None:
        self.fn, self.fn_step = lib.tree_fk, lib.ctrl_step
        f64 = np.float64
        self.M, self.N, self.E, self.n = M, _, _, n = N + E + 1, N, E, colmap.shape[1]
        # keep the constants alive: the C call reads them through their addresses
        self._c = c = dict(
            src=np.ascontiguousarray(src, np.int64),
            kc=None if affine is None else np.ascontiguousarray(
                np.concatenate([affine[0], affine[1]], 1), f64),
            basis=np.ascontiguousarray(basis, f64).reshape(M, 4, 16),
            par=np.ascontiguousarray(parent, np.int64),
            axes=np.ascontiguousarray(axes, f64).reshape(N, 3),
            rev=np.ascontiguousarray(rev_mask, f64).reshape(2, N),
            pris=None if pris_mask is None else np.ascontiguousarray(pris_mask, f64).reshape(2, N),
            colmap=np.ascontiguousarray(colmap, f64))
        self._tree = _Tree(M, N, E, n, *(None if c[k] is None else _addr(c[k]) for k in (
            "src", "kc", "basis", "par", "axes", "rev", "pris", "colmap")))
        self._ref = ctypes.byref(self._tree)

    @property
    def ref(self):
        """The C description of the tree (``ctypes.byref`` of its struct), for the step kernel."""
        return self._ref

    def __call__(self, q: np.ndarray, d: np.ndarray, jacobian: bool = True):
        """q (B, n), d (B, 2, 3) -> tips (B, 2, 3), J (B, 6, n) or None, W (M, B, 4, 4)."""
        B, M, n = q.shape[0], self.M, self.n
        q = np.ascontiguousarray(q, np.float64)
        d = np.ascontiguousarray(d, np.float64)
        nw, nt = M * B * 16, B * 6
        out = np.empty(nw + nt + (nt * n if jacobian else 0))
        self.fn(self._ref, B, _addr(q), _addr(d), _addr(out), int(jacobian))
        J = out[nw + nt:].reshape(B, 6, n) if jacobian else None
        return out[nw:nw + nt].reshape(B, 2, 3), J, out[:nw].reshape(M, B, 4, 4)


class _Ctrl(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int64), ("gaze", ctypes.c_int64), ("gaze_node", ctypes.c_int64)] + [
        (k, ctypes.c_double) for k in ("lam0_sq", "c_e", "eps", "gain", "gaze_step")] + [
        (k, ctypes.c_void_p) for k in ("mask", "winv", "q_def", "lo", "hi", "lo_m", "hi_m",
                                       "step_limit", "gaze_offset")]


class NativeStep:
    """One controller step in C on a :class:`NativeTree` (whose node ``gaze_node`` is the gaze
    joint's parent frame). ``arrays``: the step's constants as float64 arrays (n,) — ``mask``,
    ``winv``, ``q_def``, ``lo``, ``hi``, ``lo_m``, ``hi_m``, ``step_limit`` — and
    ``gaze_offset`` (3,) or None; ``scalars``: ``lam0_sq``, ``c_e``, ``eps``, ``gain``,
    ``gaze_step``; ``gaze``: the gaze joint's index or -1."""

    def __init__(self, tree: NativeTree, *, arrays: dict, scalars: dict, gaze: int,
                 gaze_node: int) -> None:
        self.tree, self.fn = tree, tree.fn_step
        self._c = c = {k: np.ascontiguousarray(v, np.float64) for k, v in arrays.items()
                       if v is not None}
        self._ctrl = _Ctrl(tree.n, gaze, gaze_node, *(float(scalars[k]) for k in (
            "lam0_sq", "c_e", "eps", "gain", "gaze_step")), *(
            _addr(c[k]) if k in c else None for k in ("mask", "winv", "q_def", "lo", "hi", "lo_m",
                                                      "hi_m", "step_limit", "gaze_offset")))
        self._ref = ctypes.byref(self._ctrl)

    def __call__(self, q, targets, offsets, alpha: float, limit_speed: bool):
        """q (B, n), targets, offsets (B, 2, 3) -> (q_new, |err| before, dq), or None when a
        system was not positive definite (the caller uses another route)."""
        B, n, M = q.shape[0], self.tree.n, self.tree.M
        q = np.ascontiguousarray(q, np.float64)
        x = np.ascontiguousarray(targets, np.float64)
        d = np.ascontiguousarray(offsets, np.float64)
        work = np.empty(M * B * 16 + B * 6 + B * 6 * n)
        out = np.empty(B * (2 * n + 1))
        qn, dq, err = out[:B * n].reshape(B, n), out[B * n:2 * B * n].reshape(B, n), out[2 * B * n:]
        rc = self.fn(self.tree.ref, self._ref, B, _addr(q), _addr(x), _addr(d), float(alpha),
                     int(limit_speed), _addr(work), _addr(qn), _addr(err), _addr(dq))
        return None if rc else (qn, err, dq)
