"""The reservoir hot path in native code (numba): one step, or a whole training cycle.

Why: at Table I size the arithmetic of one step is small (~9.4k multiply-adds per network for
eq. 2, plus ~8k each for the dense BPDC row update and the output dot products), while every
PyTorch op costs a few microseconds of dispatch on a CPU; a training step in eager PyTorch is ~20
ops, so Python/dispatch overhead, not arithmetic, dominates (see ``scripts/bench.py``). The
kernels (``torchrc.reservoir.paper_kernel``, compiled by numba on first use and cached in
torchrc's private cache folder, ``torchrc.jit``) are:

* ``Plan.step``: one step of eqs. (2)-(4) for ``K`` networks x ``B`` states (inference,
  ``Reservoir.step``, ``forward``, ``predict``);
* ``Plan.cycle``: ``T`` consecutive training steps of ``K`` networks (batch 1), each followed
  by BPDC on the output rows and IP on gain/bias -- what ``torchrc.reservoir.online.run_epoch``
  runs per cycle; learning rates come in as one value per step (the ``ExponentialLR``
  sequence). Without targets and learning rates it runs a batch-1 sequence.

Layout per network ``k`` (``P = R + O + M``; see ``torchrc.reservoir.sparse``): rows into the
outputs dense, read and updated in place in ``Reservoir.weight[k, :O]``; rows into the reservoir
as CSR (``torchrc.reservoir.sparse.FixedRows``), fixed; ``z = [u_enc, x_out, y_res]``.

Equations (the same as ``torchrc.reservoir.step`` and ``torchrc.optim``; float or double, as
the module's dtype)::

    out_i  = sum_j w_ij z_j                  i < O    (dense row)       eq. (2), outputs
    xr_i   = sum_p val_p z_col(p)            i < M    (CSR row)         eq. (2), reservoir
    y_i    = 1 / (1 + exp(-(a_i xr_i + b_i)))                          eq. (4)
    e_i    = out_i - d_i
    BPDC:  g = e - W_oo e_prev (with output feedback), n = eps + sum_j pm_j z_j^2,
           w_ij <- (w_ij - eta_b g_i z_j / n) m_ij
    IP:    q = c + (y - h)^2 / mu  (= Delta b / eta), a <- clip(a + eta_i (1/a + xr q)),
           b <- clip(b + eta_i q)

The floating-point order is the one of the compiled C kernel this replaced (so training runs give
the numbers they gave, ``torchrc.reservoir.paper_kernel``). Results equal the PyTorch path to
float rounding (``tests/test_batched.py``, float64). ``TORCHRC_NATIVE=0`` disables the kernel
(PyTorch path everywhere).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np
import torch

from torchrc.reservoir import paper_kernel as pk

if TYPE_CHECKING:
    from types import ModuleType

    from torchrc.reservoir.sparse import FixedRows

__all__ = ["Plan", "Result", "available", "load"]

_DTYPES = (torch.float32, torch.float64)


def load(dtype: torch.dtype) -> ModuleType | None:
    """The kernel module for ``dtype`` (float32/float64).

    Parameters
    ----------
    dtype : torch.dtype
        The tensors' dtype.

    Returns
    -------
    types.ModuleType or None
        The kernels, or None (``TORCHRC_NATIVE=0``, other dtypes).
    """
    if os.environ.get("TORCHRC_NATIVE", "1") == "0" or dtype not in _DTYPES:
        return None
    pk.ensure_compiled_helpers()
    return pk


def available(dtype: torch.dtype = torch.float32) -> bool:
    """Whether the native kernel runs for ``dtype``.

    Parameters
    ----------
    dtype : torch.dtype
        The tensors' dtype.

    Returns
    -------
    bool
        ``load(dtype) is not None``.
    """
    return load(dtype) is not None


_pool: ThreadPoolExecutor | None = None
_pool_size = 0


def _run(fn, args, K: int, threads: int) -> None:
    """``fn(*args, k0, k1)`` over network ranges, in ``threads`` threads (networks are
    independent; the kernels release the GIL)."""
    global _pool, _pool_size
    n = max(1, min(threads, K))
    if n == 1:
        fn(*args, 0, K)
        return
    bounds = [K * i // n for i in range(n + 1)]
    if _pool is None or _pool_size < n:
        _pool = ThreadPoolExecutor(n, thread_name_prefix="torchrc-native")
        _pool_size = n
    for f in [_pool.submit(fn, *args, k0, k1) for k0, k1 in zip(bounds[:-1], bounds[1:])]:
        f.result()


class Result:
    """One ``Plan.step``: the buffer ``arr (K, B, P + 2M) = [z | x_res | y_res]``, the new
    outputs ``out_np (K, B, O)`` and, for a step with targets, the errors ``err_np (K, B, O)``
    (``out - d``; else None), all numpy.

    The tensors ``z``, ``x_res``, ``y_res`` (views of ``arr``), ``out`` and ``err`` are made on
    first access (a step that nobody inspects makes none); the next step reads ``y_res`` and
    ``out`` straight from the arrays, the learning rules read ``arr`` and ``err_np``.
    """

    __slots__ = ("M", "P", "_buf", "_err", "_out", "_views", "arr", "err_np", "out_np")

    def __init__(self, arr: np.ndarray, out_np: np.ndarray, err_np: np.ndarray | None, P: int,
                 M: int) -> None:  # fmt: skip
        self.arr, self.out_np, self.err_np, self.P, self.M = arr, out_np, err_np, P, M
        self._buf = self._out = self._err = self._views = None

    @property
    def buf(self) -> torch.Tensor:
        """``arr`` as a tensor (shares memory)."""
        if self._buf is None:
            self._buf = torch.from_numpy(self.arr)
        return self._buf

    def _split(self):
        if self._views is None:
            self._views = self.buf.split((self.P, self.M, self.M), dim=-1)
        return self._views

    @property
    def z(self) -> torch.Tensor:
        """The presynaptic vector ``z(k)`` (K, B, P), a view of ``arr``."""
        return self._split()[0]

    @property
    def x_res(self) -> torch.Tensor:
        """The reservoir's net input ``x(k+1)`` (K, B, M), a view of ``arr``."""
        return self._split()[1]

    @property
    def y_res(self) -> torch.Tensor:
        """The reservoir's activities ``y(k+1)`` (K, B, M), a view of ``arr``."""
        return self._split()[2]

    @property
    def out(self) -> torch.Tensor:
        """The new outputs ``x_O(k+1)`` (K, B, O) (shares memory with ``out_np``)."""
        if self._out is None:
            self._out = torch.from_numpy(self.out_np)
        return self._out

    @property
    def err(self) -> torch.Tensor | None:
        """``e(k+1) = out - d`` (K, B, O) (shares memory with ``err_np``), None without targets."""
        if self._err is None and self.err_np is not None:
            self._err = torch.from_numpy(self.err_np)
        return self._err


class Plan:
    """numpy views of one ``Reservoir`` for the kernel (built by the
    module); holds references to every tensor it reads, so they stay alive. All tensors must be
    CPU, contiguous and of one dtype.

    Parameters
    ----------
    lib : types.ModuleType
        The kernel module from ``load``.
    weight : torch.Tensor
        ``(K, N, P)``; rows ``:O`` are read and, by ``cycle``, updated in place.
    m_out : torch.Tensor
        ``(K, O, P)`` 0/1 float mask of the connections into the outputs.
    pm : torch.Tensor
        ``(K, P)`` 0/1 float, the units wired to an output.
    rows : FixedRows
        ``torchrc.reservoir.sparse.FixedRows`` of ``weight[:, O:]``.
    gain : torch.Tensor
        ``(K, M)``, updated in place by ``cycle``.
    bias : torch.Tensor
        ``(K, M)``, updated in place by ``cycle``.
    centre : torch.Tensor
        ``(R,)`` input encoding centre.
    scale : torch.Tensor
        ``(R,)`` input encoding scale.
    n_inputs : int
        ``R``.
    """

    def __init__(self, lib: ModuleType, weight: torch.Tensor, m_out: torch.Tensor,
                 pm: torch.Tensor, rows: FixedRows, gain: torch.Tensor, bias: torch.Tensor,
                 centre: torch.Tensor, scale: torch.Tensor, n_inputs: int) -> None:
        K, N, P = weight.shape
        O = m_out.shape[1]
        self.lib, self.K, self.R, self.O, self.M, self.P = lib, K, n_inputs, O, N - O, P
        self.dtype = weight.dtype
        self._keep = (weight, m_out, pm, rows, gain, bias, centre, scale)
        self.w = weight.detach().numpy()
        self.m_out, self.pm = m_out.numpy(), pm.numpy()
        self.row_ptr, self.col = rows.row_ptr.numpy(), rows.col.numpy()
        self.val = rows.val.numpy()
        self.gain, self.bias = gain.detach().numpy(), bias.detach().numpy()
        self.centre, self.scale = centre.numpy(), scale.numpy()
        self.lanes = np.zeros(32 // weight.element_size(), dtype=self.w.dtype)
        dt = self.w.dtype
        self._none = (np.zeros((1, 1), dt), np.zeros(1), np.zeros((1, 1, 1), dt))
        parts = {"w": self.w, "m_out": self.m_out, "pm": self.pm, "row_ptr": self.row_ptr,
                 "col": self.col, "val": self.val, "gain": self.gain, "bias": self.bias,
                 "centre": self.centre, "scale": self.scale}
        for a in parts.values():
            if not a.flags.c_contiguous:
                raise ValueError("Plan arrays must be C-contiguous")
        dims = {"K": K, "N": N, "P": P, "R": n_inputs, "O": O, "M": N - O,
                "nnz": self.val.shape[0]}
        #: addresses and sizes of the arrays above (``paper_kernel.TABLE``; kept alive here)
        self.table = np.array([parts[n].ctypes.data if n in parts else dims[n]
                               for n in lib.TABLE], dtype=np.int64)
        self._learn = self._settle = None
        #: ``learn_np``'s (hyper, scalars) of a step without updates
        self.no_learning = (np.ones((K, 6)), np.zeros(8))
        #: free for a caller's arrays derived from this plan's tensors (dropped with the plan)
        self.start_cache: tuple | None = None
        self._entries: dict = {}

    def step(self, u: torch.Tensor, encode: bool, check: bool, x_out: torch.Tensor | None,
             y_res: torch.Tensor | Result, threads: int = 1, target: torch.Tensor | None = None
             ) -> tuple[torch.Tensor | None, Result | None]:  # fmt: skip
        """One step of K networks x B states.

        Parameters
        ----------
        u : torch.Tensor
            ``(B, R)`` shared or ``(K, B, R)`` inputs; encoded unless ``encode``.
        encode : bool
            Encode ``u`` in the kernel.
        check : bool
            Refuse NaN/inf inputs.
        x_out : torch.Tensor or None
            ``(K, B, O)``, the outputs of the state (not read when ``y_res`` is a ``Result``).
        y_res : torch.Tensor or Result
            ``(K, B, M)`` activities, or the ``Result`` of the previous step (its outputs and
            activities are then the state).
        threads : int
            Threads over the networks.
        target : torch.Tensor or None
            ``(B, O)`` or ``(K, B, O)`` desired outputs, or None.

        Returns
        -------
        out : torch.Tensor or None
            ``(K, B, O)``; None if ``check`` found NaN/inf in ``u`` (nothing written).
        result : Result or None
            The step; None as ``out``.

        Raises
        ------
        ValueError
            NaN/inf in the target.
        """
        d = None if target is None else target.detach().numpy()
        code, result = self.step_np(u.detach().numpy(), encode, check, x_out, y_res, d, threads)
        if code == 1:
            return None, None
        if code == 2:
            raise ValueError("target contains NaN or inf")
        return result.out, result

    def step_np(self, uu: np.ndarray, encode: bool, check: bool, x_out: torch.Tensor | None,
                y_res: torch.Tensor | Result, d: np.ndarray | None, threads: int
                ) -> tuple[int, Result | None]:  # fmt: skip
        """``step`` on numpy inputs.

        Parameters
        ----------
        uu : numpy.ndarray
            ``(R,)``, ``(B, R)`` or ``(K, B, R)`` inputs.
        encode : bool
            Encode ``uu`` in the kernel.
        check : bool
            Refuse NaN/inf inputs.
        x_out : torch.Tensor or None
            As in ``step``.
        y_res : torch.Tensor or Result
            As in ``step``.
        d : numpy.ndarray or None
            ``(O,)``, ``(B, O)`` or ``(K, B, O)`` desired outputs, or None.
        threads : int
            Threads over the networks.

        Returns
        -------
        tuple[int, Result or None]
            ``(0, Result)``, or ``(1, None)`` / ``(2, None)`` when ``check`` found NaN/inf in
            ``uu`` / ``d`` is not finite (nothing written).
        """
        if isinstance(y_res, Result):  # read the state straight from the previous step's arrays
            y, y_off, xo = y_res.arr, self.P + self.M, y_res.out_np
            K, B = xo.shape[:2]
        else:
            y, y_off, xo = y_res.numpy(), 0, x_out.numpy()
            K, B = x_out.shape[:2]
        if uu.ndim < 3:
            uu = uu.reshape((1,) * (3 - uu.ndim) + uu.shape)
        has_d = d is not None
        dt = self.w.dtype
        if has_d:
            d = d.reshape((1,) * (3 - d.ndim) + d.shape) if d.ndim < 3 else d
            if d.dtype != dt:
                d = d.astype(dt)
        out = np.empty((K, B, self.O), dtype=dt)
        arr = np.empty((K, B, self.P + 2 * self.M), dtype=dt)
        err = np.empty((K, B, self.O), dtype=dt) if has_d else None
        no = self._none[2]
        args = (self.w, self.row_ptr, self.col, self.val, self.gain, self.bias, self.centre,
                self.scale, uu, bool(encode), bool(check), xo, y, y_off, out, arr,
                d if has_d else no, has_d, err if has_d else no, self.lanes)  # fmt: skip
        if threads <= 1 or K == 1:
            key = (xo.flags.c_contiguous, y.flags.c_contiguous, uu.flags.c_contiguous,
                   d.flags.c_contiguous if has_d else True)  # fmt: skip
            entry = self._entries.get(key)
            if entry is None:  # compiled entry point: no type dispatch per call
                entry = self._entries[key] = self.lib.step_kernel.entry(*args, 0, K)
            code = entry(*args, 0, K)
            if code:
                return code, None
        else:  # threads: check first, so that nothing is written on bad input
            if check and not np.isfinite(uu).all():
                return 1, None
            if has_d and not np.isfinite(d).all():
                return 2, None
            _run(self.lib.step_kernel, args[:10] + (False,) + args[11:], K, threads)
        return 0, Result(arr, out, err, self.P, self.M)

    def learn_np(self, u_addr: int, d_addr: int, prev: Result, hyper: np.ndarray,
                 sc: np.ndarray) -> tuple[int, Result | None]:  # fmt: skip
        """One batch-1 step with its BPDC and IP updates, in one kernel call (``online_kernel``).

        The same arithmetic as ``step_np`` followed by ``bpdc`` and ``ip`` on its result.

        Parameters
        ----------
        u_addr : int
            Address of the ``(R,)`` raw input, C-contiguous, the plan's dtype, alive during the
            call (encoded in the kernel; NaN/inf refused).
        d_addr : int
            Address of the ``(O,)`` desired output, likewise.
        prev : Result
            The previous step (batch 1): its outputs and activities are the state, its errors
            the feedback term's ``e(k)``.
        hyper : numpy.ndarray
            ``(K, 6)`` float64 ``[BPDC lr scale, eps, IP lr scale, h, c, 1/mu]``.
        sc : numpy.ndarray
            ``(8,)`` float64 ``[lr_b, lr_i, a_min, a_max, b_max, use_b, use_i, use_prev]``.

        Returns
        -------
        tuple[int, Result or None]
            ``(code, result)``: code 0; 1 / 2 for NaN/inf in ``uu`` / ``d`` (nothing written,
            result None); 3 if BPDC made the output rows non-finite (IP not applied); 4 if IP
            made gain or bias non-finite.
        """
        K, dt, O = self.K, self.w.dtype, self.O
        out = np.empty((K, 1, O), dtype=dt)
        arr = np.empty((K, 1, self.P + 2 * self.M), dtype=dt)
        err = np.empty((K, 1, O), dtype=dt)
        e_prev = prev.err_np
        args = (self.table, u_addr, d_addr, prev.out_np, prev.arr, self.P + self.M,
                err if e_prev is None else e_prev, out, arr, err, hyper, sc, self.lanes)
        entry = self._learn
        if entry is None:
            entry = self._learn = self.lib.online_kernel.entry(*args)
        code, _ = entry(*args)
        if code == 1 or code == 2:
            return code, None
        return code, Result(arr, out, err, self.P, self.M)

    def start(self, x_out: torch.Tensor, y_res: torch.Tensor, err: torch.Tensor | None) -> Result:
        """A batch-1 state given as tensors as a ``Result``: what ``learn_np`` reads.

        Parameters
        ----------
        x_out : torch.Tensor
            ``(K, 1, O)`` outputs.
        y_res : torch.Tensor
            ``(K, 1, M)`` activities.
        err : torch.Tensor or None
            ``(K, 1, O)`` errors of the state's step, or None.

        Returns
        -------
        Result
            Its ``arr`` holds ``y_res`` at ``[P + M:]`` (the rest zero); ``out_np`` and
            ``err_np`` are copies of ``x_out`` and ``err``.
        """
        dt = self.w.dtype
        arr = np.zeros((self.K, 1, self.P + 2 * self.M), dtype=dt)
        arr[:, :, self.P + self.M:] = y_res.detach().numpy()
        e = None if err is None else np.array(err.detach().numpy(), dtype=dt, order="C")
        return Result(arr, np.array(x_out.detach().numpy(), dtype=dt, order="C"), e, self.P,
                      self.M)

    def settle(self, u: np.ndarray, x0: np.ndarray, steps: int, out: np.ndarray) -> int:
        """``predict_sequence`` of one raw sample in one kernel call (``settle_kernel``).

        From the fixed start ``x0``, ``steps`` steps on ``u`` and one more; the running state
        is not read or written.

        Parameters
        ----------
        u : numpy.ndarray
            ``(R,)`` raw input, C-contiguous, the plan's dtype.
        x0 : numpy.ndarray
            ``(K, N)`` start ``[x_out | x_res]``, C-contiguous, the plan's dtype.
        steps : int
            Settling steps before the query step (>= 0).
        out : numpy.ndarray
            ``(K, O)``, C-contiguous, the plan's dtype: receives the query step's outputs.

        Returns
        -------
        int
            0; 1 if ``u`` holds NaN or inf (nothing computed); 3 if an output is not finite.
        """
        if self._settle is None:  # the output mask as CSR (read live from ``w`` there)
            present = self.m_out.reshape(self.K * self.O, self.P) != 0
            ptr = np.zeros(self.K * self.O + 1, dtype=np.int64)
            np.cumsum(present.sum(1), out=ptr[1:])
            cols = np.nonzero(present)[1].astype(np.int32)
            args = (self.table, ptr, cols, x0, u, int(steps), out, self.lanes)
            self._settle = (ptr, cols, self.lib.settle_kernel.entry(*args))
        ptr, cols, entry = self._settle
        return entry(self.table, ptr, cols, x0, u, steps, out, self.lanes)

    def bpdc(self, result: Result, err: np.ndarray, err_prev: np.ndarray | None, use_prev: bool,
             lr: float, eps: np.ndarray, scale: np.ndarray) -> tuple[bool, float]:  # fmt: skip
        """One BPDC update of the output rows from the kernel step ``result`` (mean over its B
        states).

        Parameters
        ----------
        result : Result
            The kernel step.
        err : numpy.ndarray
            ``(K, B, O)`` errors ``e(k+1)``, the plan's dtype.
        err_prev : numpy.ndarray or None
            ``(K, B, O)`` errors ``e(k)``, used when ``use_prev``.
        use_prev : bool
            Add the output-feedback term of ``err_prev``.
        lr : float
            The learning rate ``eta``.
        eps : numpy.ndarray
            ``(K,)`` float64 per-network epsilon.
        scale : numpy.ndarray
            ``(K,)`` float64 per-network multipliers of ``lr``.

        Returns
        -------
        tuple[bool, float]
            ``(finite, sq)``: whether the updated rows are finite, and the sum of the squared
            errors (float64).
        """
        ep = err_prev if use_prev else err
        args = (self.w, self.m_out, self.pm, result.arr, self.P, err, ep, use_prev, self.R, lr,
                eps, scale, self.lanes)  # fmt: skip
        return self._entry(self.lib.bpdc_kernel, args)(*args)

    def ip(self, result: Result, lr: float, hyper: np.ndarray,
           bounds: tuple[float, float, float]) -> bool:
        """One IP update of gain and bias from the kernel step ``result`` (mean over its B
        states).

        Parameters
        ----------
        result : Result
            The kernel step.
        lr : float
            The learning rate ``eta``.
        hyper : numpy.ndarray
            ``(K, 4)`` float64 ``[lr scale, h, c, 1/mu]``.
        bounds : tuple[float, float, float]
            ``(a_min, a_max, b_max)``.

        Returns
        -------
        bool
            Whether gain and bias are finite.
        """
        args = (self.gain, self.bias, result.arr, self.P, lr, hyper, *bounds)
        return self._entry(self.lib.ip_kernel, args)(*args)

    def _entry(self, kernel, args):
        """The compiled entry point of ``kernel`` for ``args`` (arrays made by this plan or the
        kernel step: C-contiguous, the plan's dtype), made once per kernel."""
        entry = self._entries.get(kernel)
        if entry is None:
            entry = self._entries[kernel] = kernel.entry(*args)
        return entry

    def cycle(self, u: torch.Tensor, d: torch.Tensor | None, x_out: torch.Tensor,
              x_res: torch.Tensor, y_res: torch.Tensor, e_prev: torch.Tensor,
              has_prev: torch.Tensor, lr_b: torch.Tensor | None, lr_i: torch.Tensor | None,
              hyper: torch.Tensor, bounds: tuple[float, float, float], feedback: bool,
              threads: int = 1, outs: torch.Tensor | None = None
              ) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
        """T steps (batch 1), with learning if ``lr_b``/``lr_i``; see the module docstring.

        Parameters
        ----------
        u : torch.Tensor
            ``(T, R)`` encoded inputs.
        d : torch.Tensor or None
            ``(T, O)`` targets, or None (no targets).
        x_out : torch.Tensor
            ``(K, O)`` state outputs, updated in place.
        x_res : torch.Tensor
            ``(K, M)`` state net inputs, updated in place.
        y_res : torch.Tensor
            ``(K, M)`` state activities, updated in place.
        e_prev : torch.Tensor
            ``(K, O)`` previous errors, updated in place.
        has_prev : torch.Tensor
            ``(K,)`` int32, whether ``e_prev`` holds an error; updated in place.
        lr_b : torch.Tensor or None
            ``(T,)`` float64 BPDC learning rate of each step, or None (no BPDC).
        lr_i : torch.Tensor or None
            ``(T,)`` float64 IP learning rate of each step, or None (no IP).
        hyper : torch.Tensor
            ``(K, 6)`` float64 ``[BPDC lr scale, IP lr scale, eps, h, c, 1/mu]``.
        bounds : tuple[float, float, float]
            ``(a_min, a_max, b_max)``.
        feedback : bool
            The network has output->output connections (BPDC's feedback term).
        threads : int
            Threads over the networks.
        outs : torch.Tensor or None
            ``(T, K, 1, O)``, receives every step's outputs, or None.

        Returns
        -------
        sq : torch.Tensor
            ``(K,)`` float64 sums of the squared errors.
        z_last : torch.Tensor
            ``(K, P)``, the last step's presynaptic vector.
        """
        sq = torch.zeros(self.K, dtype=torch.float64)
        z_last = torch.empty(self.K, self.P, dtype=x_out.dtype)
        no_d, no_lr, no_outs = self._none
        args = (
            self.w, self.m_out, self.pm, self.row_ptr, self.col, self.val, self.gain, self.bias,
            u.numpy(), no_d if d is None else d.numpy(), d is not None, x_out.numpy(),
            x_res.numpy(), y_res.numpy(), e_prev.numpy(), has_prev.numpy(),
            no_lr if lr_b is None else lr_b.numpy(), lr_b is not None,
            no_lr if lr_i is None else lr_i.numpy(), lr_i is not None, hyper.numpy(),
            *map(float, bounds), bool(feedback), sq.numpy(), z_last.numpy(),
            no_outs if outs is None else outs.numpy().reshape(outs.shape[0], self.K, self.O),
            outs is not None, self.lanes,
        )  # fmt: skip
        _run(self.lib.cycle_kernel, args, self.K, threads)
        return sq, z_last
