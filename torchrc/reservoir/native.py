"""Optional compiled kernel for the reservoir hot path: one step, or a whole training cycle.

Why: at Table I size the arithmetic of one step is small (~9.4k multiply-adds per network for
eq. 2, plus ~8k each for the dense BPDC row update and the output dot products), while every
PyTorch op costs a few microseconds of dispatch on a CPU; a training step in eager PyTorch is ~20
ops, so Python/dispatch overhead, not arithmetic, dominates (see ``scripts/bench.py``).
``torch.compile`` does not help here: calling a compiled graph costs more than the eager step.
This module instead compiles ~250 lines of C (``kernel.c``, package data next to this file) with
the system C compiler on first use, caches the shared library, and calls it through ``ctypes``
(which releases the GIL):

* ``rc_step``: one step of eqs. (2)-(4) for ``K`` networks x ``B`` states (inference,
  :meth:`Reservoir.step`, ``forward``, ``predict``);
* ``rc_cycle``: ``T`` consecutive training steps of ``K`` networks (batch 1), each followed by
  BPDC on the output rows and IP on gain/bias -- what :func:`torchrc.reservoir.online.run_epoch` runs per
  cycle; learning rates come in as one value per step (the ``ExponentialLR`` sequence). Without
  targets and learning rates it runs a batch-1 sequence (``Reservoir.forward``, ``predict``).

Layout per network ``k`` (``P = R + O + M``; see :mod:`torchrc.reservoir.sparse`):

* rows into the outputs: dense, read and updated in place in ``Reservoir.weight[k, :O]``;
* rows into the reservoir: CSR (:class:`torchrc.reservoir.sparse.FixedRows`), fixed;
* ``z = [u_enc, x_out, y_res]`` in a local buffer.

Equations (the same as :mod:`torchrc.reservoir.step` and :mod:`torchrc.optim`; float or double, as
the module's dtype)::

    out_i  = sum_j w_ij z_j                  i < O    (dense row)       eq. (2), outputs
    xr_i   = sum_p val_p z_col(p)            i < M    (CSR row)         eq. (2), reservoir
    y_i    = 1 / (1 + exp(-(a_i xr_i + b_i)))                          eq. (4)
    e_i    = out_i - d_i
    BPDC:  g = e - W_oo e_prev (with output feedback), n = eps + sum_j pm_j z_j^2,
           w_ij <- (w_ij - eta_b g_i z_j / n) m_ij
    IP:    q = c + (y - h)^2 / mu  (= Delta b / eta), a <- clip(a + eta_i (1/a + xr q)),
           b <- clip(b + eta_i q)

Results equal the PyTorch path to float rounding (summation order, FMA, ``exp``): the tests
compare both in float64 (``tests/test_batched.py``).

Control: ``TORCHRC_NATIVE=0`` disables the kernel (PyTorch path everywhere); ``TORCHRC_CC`` picks
the compiler (default ``cc``) and ``TORCHRC_CC_TIMEOUT`` its timeout. The library is built and
cached by :mod:`torchrc.build` (a private cache folder, verified before loading).
Without a working compiler or a trusted cache :func:`load` returns None and everything runs in
PyTorch (a warning says why, once).
"""

from __future__ import annotations

import ctypes
import os
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

from torchrc.build import compile_library, dlopen

__all__ = ["Plan", "Result", "available", "build", "load", "reset"]

_VARIANTS = {torch.float32: ("float", "expf"), torch.float64: ("double", "exp")}
_SOURCE = Path(__file__).with_name("kernel.c")


def _compile(dtype: torch.dtype):
    real, exp = _VARIANTS[dtype]
    return compile_library(_SOURCE, f"rc_{real}", [f"-DREAL={real}", f"-DEXP={exp}"])
_libs: dict = {}
_fds: list[int] = []  # descriptors of the loaded libraries (see torchrc.build.dlopen)
_lock = threading.Lock()
_warned = False


class _Net(ctypes.Structure):
    _fields_ = [
        ("K", ctypes.c_int64),
        ("R", ctypes.c_int64),
        ("O", ctypes.c_int64),
        ("M", ctypes.c_int64),
        ("w", ctypes.c_void_p),
        ("w_k", ctypes.c_int64),
        ("m_out", ctypes.c_void_p),
        ("pm", ctypes.c_void_p),
        ("row_ptr", ctypes.c_void_p),
        ("col", ctypes.c_void_p),
        ("val", ctypes.c_void_p),
        ("gain", ctypes.c_void_p),
        ("bias", ctypes.c_void_p),
        ("centre", ctypes.c_void_p),
        ("scale", ctypes.c_void_p),
    ]


def build(dtype: torch.dtype) -> Path:
    """Path of the verified compiled library for ``dtype`` (float32/float64), building it if
    needed (:func:`torchrc.build.compile_library`).

    Raises :class:`~torchrc.build.CacheError` for an untrusted cache folder,
    RuntimeError when no compiler works or it times out, KeyError for other dtypes.
    """
    path, fd = _compile(dtype)
    os.close(fd)
    return path


def reset() -> None:
    """Forget the loaded libraries and the fallback warning: the next :func:`load` checks the
    cache again (after changing ``TORCHRC_CACHE``, and for tests)."""
    global _warned
    with _lock:
        _libs.clear()
        _warned = False


def load(dtype: torch.dtype):
    """The kernel library for ``dtype`` (float32/float64), compiling it on first use; else None.

    None when ``TORCHRC_NATIVE=0``, for other dtypes, or when compiling fails (warned once).
    """
    global _warned
    if os.environ.get("TORCHRC_NATIVE", "1") == "0" or dtype not in _VARIANTS:
        return None
    with _lock:
        if dtype in _libs:
            return _libs[dtype]
        lib = None
        try:
            path, fd = _compile(dtype)
            _fds.append(fd)
            lib = dlopen(path, fd)
            vp, i64, f64, i32 = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double, ctypes.c_int
            lib.rc_step.argtypes = [vp, i64, vp, i64, i32, i32, vp, i64, vp, i64, vp, vp, i64, i64]
            lib.rc_cycle.argtypes = [vp, i64, vp, vp, vp, vp, vp, vp, vp, vp, vp, vp]
            lib.rc_cycle.argtypes += [f64, f64, f64, i32, vp, vp, vp, i64, i64]
            lib.rc_step.restype = lib.rc_cycle.restype = ctypes.c_int
        except (OSError, RuntimeError) as exc:  # CacheError is a RuntimeError
            if not _warned:
                warnings.warn(
                    f"torchrc.reservoir.native: compiled kernel unavailable ({exc}); using PyTorch ops",
                    RuntimeWarning,
                    stacklevel=3,
                )
                _warned = True
        _libs[dtype] = lib
        return lib


def available(dtype: torch.dtype = torch.float32) -> bool:
    """Whether the compiled kernel can run for ``dtype`` (compiles it if needed)."""
    return load(dtype) is not None


_pool: ThreadPoolExecutor | None = None
_pool_size = 0


def _chunks(K: int, threads: int):
    n = max(1, min(threads, K))
    bounds = [K * i // n for i in range(n + 1)]
    return list(zip(bounds[:-1], bounds[1:]))


def _run(fn, args, K: int, threads: int) -> None:
    """Call ``fn(*args, k0, k1)`` over network ranges, in ``threads`` threads (networks are
    independent, ctypes releases the GIL)."""
    global _pool, _pool_size
    if threads <= 1 or K == 1:
        rc = fn(*args, 0, K)
    else:
        chunks = _chunks(K, threads)
        if _pool is None or _pool_size < len(chunks):
            _pool = ThreadPoolExecutor(len(chunks), thread_name_prefix="torchrc-native")
            _pool_size = len(chunks)
        rc = max(f.result() for f in [_pool.submit(fn, *args, *c) for c in chunks])
    if rc == 1:
        raise MemoryError("torchrc.reservoir.native: kernel could not allocate its buffers")
    return rc


def _ptr(t: torch.Tensor | None) -> int | None:
    return None if t is None else t.data_ptr()


class Result:
    """The buffer ``(K, B, P + 2M) = [z | x_res | y_res]`` of one :meth:`Plan.step`.

    ``z``, ``x_res``, ``y_res`` are views made on first access (a step that nobody inspects makes
    none); the next step reads ``y_res`` through ``y_ptr``/``ld`` directly.
    """

    __slots__ = ("M", "P", "_views", "buf", "ld")

    def __init__(self, buf: torch.Tensor, P: int, M: int) -> None:
        self.buf, self.P, self.M, self.ld, self._views = buf, P, M, P + 2 * M, None

    @property
    def y_ptr(self) -> int:
        """Address of ``y_res[0, 0]`` (from ``buf`` each time: a deep copy moves it)."""
        return self.buf.data_ptr() + (self.P + self.M) * self.buf.element_size()

    def _split(self):
        if self._views is None:
            self._views = self.buf.split((self.P, self.M, self.M), dim=-1)
        return self._views

    @property
    def z(self) -> torch.Tensor:
        return self._split()[0]

    @property
    def x_res(self) -> torch.Tensor:
        return self._split()[1]

    @property
    def y_res(self) -> torch.Tensor:
        return self._split()[2]


class Plan:
    """Pointers of one :class:`~torchrc.reservoir.Reservoir` for the kernel (built by the module).

    Holds references to every tensor it points into, so they stay alive. All tensors must be CPU,
    contiguous (``weight`` may be any tensor whose rows ``[:O]`` of each network are contiguous)
    and of one dtype.

    Parameters
    ----------
    lib : the library from :func:`load`
    weight : (K, N, P); rows ``:O`` are read and, by :meth:`cycle`, updated in place
    m_out : (K, O, P) 0/1 float mask;  pm : (K, P) 0/1 float (units wired to an output)
    rows : :class:`torchrc.reservoir.sparse.FixedRows` of ``weight[:, O:]``
    gain, bias : (K, M), updated in place by :meth:`cycle`
    centre, scale : (R,) input encoding
    """

    def __init__(self, lib, weight, m_out, pm, rows, gain, bias, centre, scale, n_inputs: int):
        K, N, P = weight.shape
        O = m_out.shape[1]
        self.lib, self.K, self.R, self.O, self.M, self.P = lib, K, n_inputs, O, N - O, P
        self._keep = (weight, m_out, pm, rows, gain, bias, centre, scale)
        self.net = _Net(
            K, n_inputs, O, N - O,
            weight.data_ptr(), weight.stride(0), m_out.data_ptr(), pm.data_ptr(),
            rows.row_ptr.data_ptr(), rows.col.data_ptr(), rows.val.data_ptr(),
            gain.data_ptr(), bias.data_ptr(), centre.data_ptr(), scale.data_ptr(),
        )  # fmt: skip
        self._ref = ctypes.byref(self.net)

    def step(self, u, encode: bool, check: bool, x_out, y_res, threads: int = 1):
        """One step of K networks x B states.

        u (B, R) shared or (K, B, R), contiguous; encoded unless ``encode``; ``check``: refuse
        NaN/inf inputs. x_out (K, B, O): the state, with unit last stride and (K, B) collapsible;
        y_res: a (K, B, M) tensor like that, or the :class:`Result` of the previous step.
        Returns ``(out (K, B, O), Result)``, or ``(None, None)`` if ``check`` found NaN/inf.
        """
        K, B = x_out.shape[:2]
        out = x_out.new_empty(K, B, self.O)
        buf = x_out.new_empty(K, B, self.P + 2 * self.M)
        if isinstance(y_res, Result):
            y_ptr, y_ld = y_res.y_ptr, y_res.ld
        else:
            y_ptr, y_ld = y_res.data_ptr(), y_res.stride(1)
        u_k = 0 if u.ndim == 2 else B * self.R
        args = (self._ref, B, u.data_ptr(), u_k, encode, check, x_out.data_ptr(),
                x_out.stride(1), y_ptr, y_ld, out.data_ptr(), buf.data_ptr())  # fmt: skip
        if threads <= 1 or K == 1:
            rc = self.lib.rc_step(*args, 0, K)
        else:
            rc = _run(self.lib.rc_step, args, K, threads)
        if rc == 2:
            return None, None
        return out, Result(buf, self.P, self.M)

    def cycle(self, u, d, x_out, x_res, y_res, e_prev, has_prev, lr_b, lr_i, hyper, bounds,
              feedback: bool, threads: int = 1, outs=None):
        """T steps (batch 1), with learning if ``lr_b``/``lr_i``; see the module docstring.

        u (T, R) encoded, d (T, O) or None (no targets); state x_out (K, O), x_res, y_res (K, M),
        e_prev (K, O), has_prev (K,) int32, all updated in place; lr_b, lr_i (T,) float64 or
        None; hyper (K, 6) float64; bounds = (a_min, a_max, b_max); outs (T, K, O) or None:
        receives every step's outputs. Returns (sq (K,) float64, z_last (K, P)).
        """
        sq = torch.zeros(self.K, dtype=torch.float64)
        z_last = torch.empty(self.K, self.P, dtype=x_out.dtype)
        args = (self._ref, u.shape[0], u.data_ptr(), _ptr(d), x_out.data_ptr(),
                x_res.data_ptr(), y_res.data_ptr(), e_prev.data_ptr(), has_prev.data_ptr(),
                _ptr(lr_b), _ptr(lr_i), hyper.data_ptr(), *map(float, bounds), int(feedback),
                sq.data_ptr(), z_last.data_ptr(), _ptr(outs))  # fmt: skip
        _run(self.lib.rc_cycle, args, self.K, threads)
        return sq, z_last
