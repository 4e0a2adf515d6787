"""The native route of the general reservoir step (``torchrc.reservoir.esn_kernel``).

``GeneralPlan`` holds the CSR of the fixed rows into the reservoir and numpy views of every
tensor the kernel reads; ``GeneralPlanCache`` rebuilds it when ``weight``/``mask`` change in
place other than by a readout rule writing only the output rows (version counters), or when a
tensor is replaced. ``native_run`` runs ``T`` steps of a state in one kernel call and
records the same step trace as ``T`` PyTorch steps would leave.
"""

from __future__ import annotations

import ctypes
import functools
import sys
from typing import TYPE_CHECKING

import numpy as np
import torch

from torchrc.compat.torch import tensor_version
from torchrc.reservoir.config import ACTIVATIONS
from torchrc.reservoir.esn_kernel import ensure_helpers, run_kernel
from torchrc.reservoir.sparse import fixed_rows, padded_rows
from torchrc.reservoir.state import ReservoirState, StepTrace

if TYPE_CHECKING:
    from numpy.typing import DTypeLike

    from torchrc.reservoir.network import Reservoir

__all__ = ["GeneralPlan", "GeneralPlanCache", "advise_huge_pages", "native_run"]

_EMPTY: dict = {}

#: ``native_run`` asks Linux for transparent huge pages on state records at least this large
HUGE_PAGES_FROM = 4 << 20
_HUGE = 2 << 20  # bytes per huge page (x86-64)


@functools.cache
def _madvise():
    if not sys.platform.startswith("linux"):
        return None
    try:
        fn = ctypes.CDLL(None, use_errno=True).madvise
    except (OSError, AttributeError):
        return None
    fn.argtypes, fn.restype = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int], ctypes.c_int
    return fn


def advise_huge_pages(t: torch.Tensor) -> bool:
    """Ask for transparent huge pages on the (untouched) memory of a large new tensor.

    A fresh ``torch.empty`` of tens of MB is mapped on first write, one 4 KiB page fault per
    page: for a state record ``(T, 500)`` float64 that is one fault per step, which cost as
    much as a quarter of the step on the machine measured. With ``MADV_HUGEPAGE`` (Linux,
    ``/sys/kernel/mm/transparent_hugepage/enabled`` = ``always`` or ``madvise``) the kernel maps
    2 MiB at a time. Contents and semantics are unchanged; where it is not available nothing
    happens.

    Parameters
    ----------
    t : torch.Tensor
        A contiguous CPU tensor not written yet.

    Returns
    -------
    bool
        Whether the advice was given and accepted.
    """
    fn = _madvise()
    n = t.numel() * t.element_size()
    if fn is None or n < HUGE_PAGES_FROM or t.device.type != "cpu":
        return False
    a = t.data_ptr()
    lo, hi = (a + _HUGE - 1) // _HUGE * _HUGE, (a + n) // _HUGE * _HUGE
    return hi > lo and fn(lo, hi - lo, 14) == 0  # 14: MADV_HUGEPAGE


class GeneralPlan:
    """numpy views of one reservoir for ``run_kernel``.

    Parameters
    ----------
    res : Reservoir
        The network (general form, CPU, float32/64).
    """

    def __init__(self, res: Reservoir) -> None:
        ensure_helpers()  # the kernels' math intrinsics, before their first call
        O, K = res.n_outputs, res.n_networks
        w = res.weight.detach()
        rows = fixed_rows(w[:, O:])
        # rows padded to 4-lane groups, sorted by length; unsigned indices (no wraparound)
        pr = padded_rows(rows)
        self.row_ptr, self.col, self.val, self.order = pr.row_ptr, pr.col, pr.val, pr.order
        R = res.n_inputs  # do the rows read the outputs (columns R ... R + O - 1)?
        self.feedback = bool(((pr.col >= R) & (pr.col < R + O)).any())
        self.w_out = w[:, :O].numpy()
        ob = res.out_bias
        self.out_bias = (ob.detach() if ob is not None
                         else torch.zeros(K, O, dtype=w.dtype)).numpy()  # fmt: skip
        self.gain, self.bias = res.gain.detach().numpy(), res.bias.detach().numpy()
        self.centre = res.input_centre.numpy()
        self.scale = res.input_scale.numpy()
        self.no_centre, self.no_scale = np.zeros_like(self.centre), np.ones_like(self.scale)
        cfg = res.config
        self.leak, self.act = float(cfg.leak_rate), ACTIVATIONS[cfg.activation]
        self.after = cfg.readout == "after"
        self.keep = (w, rows, ob, res.gain, res.bias, res.input_centre, res.input_scale)

    def empty(self, dtype: DTypeLike, *shape: int) -> np.ndarray:
        """A shared (cached, uninitialised) placeholder array.

        Parameters
        ----------
        dtype : numpy.typing.DTypeLike
            Its dtype.
        *shape : int
            Its shape.

        Returns
        -------
        numpy.ndarray
            The same array for the same ``(dtype, shape)``; never read by the kernel.
        """
        key = (dtype, shape)
        e = _EMPTY.get(key)
        if e is None:
            e = _EMPTY[key] = np.empty(shape, dtype=dtype)
        return e

    def run(self, u: np.ndarray, closed_from: int, x_out: np.ndarray, y_res: np.ndarray,
            states: np.ndarray, outs: np.ndarray, z_last: np.ndarray, x_last: np.ndarray,
            encoded: bool = False) -> None:  # fmt: skip
        """Run ``run_kernel`` on this plan; the arrays are written in place.

        Parameters
        ----------
        u : numpy.ndarray
            ``(T, B or 1, R)`` inputs.
        closed_from : int
            First step whose input is the previous output (``T``: open loop throughout).
        x_out : numpy.ndarray
            ``(K, B, O)`` outputs, the start state; updated.
        y_res : numpy.ndarray
            ``(K, B, M)`` reservoir activities, the start state; updated.
        states : numpy.ndarray
            ``(T, K, B, M)`` recorded states, or an empty placeholder (``empty``).
        outs : numpy.ndarray
            ``(T, K, B, O)`` outputs of every step, or an empty placeholder (``empty``).
        z_last : numpy.ndarray
            ``(K, B, P)`` the last step's presynaptic vector.
        x_last : numpy.ndarray
            ``(K, B, M)`` the last step's net input.
        encoded : bool
            ``u`` is already encoded.
        """
        c, s = (self.no_centre, self.no_scale) if encoded else (self.centre, self.scale)
        run_kernel(u, closed_from, c, s, self.row_ptr, self.col, self.val, self.order,
                   self.w_out, self.out_bias, self.gain, self.bias, self.leak, self.act,
                   self.after, self.feedback, x_out, y_res, states, outs, z_last,
                   x_last)  # fmt: skip


class GeneralPlanCache:
    """Cache of a reservoir's ``GeneralPlan`` (never saved or copied)."""

    __slots__ = ("key", "plan")

    def __init__(self) -> None:
        self.plan = self.key = None

    def __deepcopy__(self, memo):
        return GeneralPlanCache()

    def __getstate__(self):
        return None

    def __reduce__(self):  # a pickled copy starts empty (None state would leave slots unset)
        return (GeneralPlanCache, ())

    def __setstate__(self, state) -> None:
        self.__init__()

    def _key(self, res):
        return (id(res.weight), tensor_version(res.weight), id(res.mask),
                tensor_version(res.mask), id(res.gain), id(res.bias), id(res.out_bias))

    def get(self, res: Reservoir) -> GeneralPlan | None:
        """The plan for ``res``'s current tensors (rebuilt when they changed).

        Parameters
        ----------
        res : Reservoir
            The network.

        Returns
        -------
        GeneralPlan or None
            None (PyTorch ops) with ``native=False``, off CPU, not float32/64, or with grad.
        """
        w = res.weight
        if not res.native or w.device.type != "cpu" or w.requires_grad or \
                w.dtype not in (torch.float32, torch.float64):
            return None
        key = self._key(res)
        if key != self.key:
            self.plan, self.key = GeneralPlan(res), key
        return self.plan

    def outputs_updated(self, res: Reservoir, version_before: int) -> None:
        """Only the output rows (and the readout bias) changed: the CSR stays valid.

        Parameters
        ----------
        res : Reservoir
            The network.
        version_before : int
            ``weight``'s version counter before the write.
        """
        if self.key is not None and self.key[1] == version_before:
            self.key = self._key(res)


def native_run(st: ReservoirState, plan: GeneralPlan, u: torch.Tensor,
               target: torch.Tensor | None = None, closed_from: int | None = None,
               record_states: bool = False, encoded: bool = False,
               record_outputs: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``T`` steps of the state ``st`` in one kernel call.

    Parameters
    ----------
    st : ReservoirState
        The state, updated (and its last-step trace recorded).
    plan : GeneralPlan
        The plan of the reservoir.
    u : torch.Tensor
        ``(T, B or 1, R)`` raw inputs (already encoded with ``encoded``).
    target : torch.Tensor or None
        ``(K, B, O)``, the last step's desired output (its error is recorded, as a PyTorch step
        would), or None.
    closed_from : int or None
        From this step on the input is the previous output (closed loop); None: open loop.
    record_states : bool
        Also return the reservoir states.
    encoded : bool
        ``u`` is already encoded.
    record_outputs : bool
        Return every step's outputs; False: only the last step's (the kernel then skips the
        readout where nothing reads it: state collection).

    Returns
    -------
    outs : torch.Tensor
        ``(T, K, B, O)``, or ``(1, K, B, O)`` (the last step) without ``record_outputs``.
    states : torch.Tensor or None
        ``(T, K, B, M)`` with ``record_states``, else None.
    """
    K, B, O = st.x_out.shape
    M = st.y_res.shape[2]
    T, R = u.shape[0], u.shape[2]
    dt = st.x_out.dtype
    x_out = st.x_out.contiguous().clone()
    y_res = st.y_res.contiguous().clone()
    outs = torch.empty(T if record_outputs else 1, K, B, O, dtype=dt)
    states = torch.empty(T, K, B, M, dtype=dt) if record_states else None
    if states is not None:
        advise_huge_pages(states)
    z_last = torch.empty(K, B, R + O + M, dtype=dt)
    x_last = torch.empty(K, B, M, dtype=dt)
    npdt = x_out.numpy().dtype
    plan.run(u.detach().contiguous().numpy(), T if closed_from is None else closed_from,
             x_out.numpy(), y_res.numpy(),
             states.numpy() if states is not None else plan.empty(npdt, 0, 1, 1, 1),
             outs.numpy() if record_outputs else plan.empty(npdt, 0, 1, 1, 1), z_last.numpy(),
             x_last.numpy(), encoded)  # fmt: skip
    if not record_outputs:
        outs[0] = x_out
    err = None if target is None else outs[-1] - target
    err_prev = st.err if T == 1 else None
    st.index += T
    st.trace = StepTrace(z_last, outs[-1], x_last, y_res, err, err_prev, st.index)
    st.set_torch(outs[-1], x_last, y_res, err)
    return outs, states
