"""Optional compiled route of the kinematic tree's numpy forward kinematics (batch 1 speed).

At batch 1 the numpy route (:class:`torchrc.robot.tree._NumpyTree`) is ~30 small array
operations, each a microsecond of interpreter overhead for a few dozen multiply-adds. This module
evaluates the same tree (the same nodes, constants and equations, ``tree_kernel.c``, package data
next to this file) in one C call: the forward kinematics of every node, both tool tips and the
(6, n) tool-tip Jacobian. The library is built on first use by the system C compiler, cached and
verified by :mod:`torchrc.build` (a private cache folder, SHA-256 checked before loading), and
called through ``ctypes``. Float64 only; results equal the numpy route to float rounding (FMA,
summation order), tested in ``tests/test_fast_step.py``.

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

__all__ = ["NativeTree", "load"]

_SOURCE = Path(__file__).with_name("tree_kernel.c")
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
            _lib = lib
        except (OSError, RuntimeError) as exc:  # CacheError is a RuntimeError
            warnings.warn(f"torchrc.robot.tree_native: compiled kernel unavailable ({exc}); "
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
    """The compiled evaluation of a ``_NumpyTree``'s constants (float64).

    Parameters: the numpy route's arrays — ``src`` (M,), ``affine`` ((M, 1), (M, 1)) or None,
    ``basis`` (M, 4, 16), ``parent`` (M,) (the first jump), ``axes`` (N, 3), ``rev_mask``,
    ``pris_mask`` (2, N) or None, ``colmap`` (N, n); ``N`` moving nodes, ``E`` output frames.
    """

    def __init__(self, lib, *, src, affine, basis, parent, axes, rev_mask, pris_mask, colmap,
                 N: int, E: int) -> None:
        self.fn = lib.tree_fk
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
