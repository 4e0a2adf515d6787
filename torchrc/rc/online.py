"""Online training of a readout on a running reservoir, per sample, in native code.

    trainer = torchrc.rc.OnlineTrainer(net, torchrc.readouts.RLS(forgetting=0.9999))
    for u_t, d_t in stream:
        y_t = trainer.step(u_t, d_t)        # a-priori prediction, then the readout update
    trainer.run(u, y, washout=100, epochs=3)   # or a whole series (native loop)
    trainer.finish()                         # the readout into net, the state back into net

Everything is checked once at construction (a single general-form reservoir with the readout
of the new state and no output feedback, an online readout: RLS, LMS or BPDC) and every buffer
is allocated then; ``OnlineTrainer.step`` makes one native call
(``torchrc.rc.online_kernel.online_step_at``: reservoir step + readout update) with five
scalars: the address of a table of the buffers' addresses, made once, those of ``u`` and
``d`` and two zeros naming the float and index dtypes (a CPU tensor of the network's dtype and shape is read in place; anything else is
checked and copied into a buffer first). The
readout reads what the network's outputs read (``[u_enc, x]`` with ``readout_inputs=True``).

``OnlineTrainer.run`` handles the washout once: the first ``washout`` steps only drive the
reservoir (one native run), the state after them is kept, and every epoch restarts from it (no
pass spent on washout per epoch). A tqdm bar shows long runs; ``log_dir`` writes the a-priori
MSE every ``log_every`` steps to TensorBoard.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from torchrc.errors import DataError, ReadoutError
from torchrc.rc.checks import as_series, check_washout
from torchrc.rc.online_kernel import FLOATS, TABLE, ensure_helpers, online_run, online_step_at
from torchrc.rc.progress import Progress
from torchrc.readouts.online import OnlineReadout
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from torchrc.reservoir.network import Reservoir

__all__ = ["OnlineTrainer"]


class OnlineTrainer:
    """Per-sample online training of ``readout`` on ``net`` (see the module docstring).

    Parameters
    ----------
    net : torchrc.Reservoir
        Single network, general (echo-state) form, ``readout="after"``, ``feedback=False``,
        CPU, float32/float64. Its current state (zeros if none) is where training starts.
    readout : torchrc.readouts.RLS, LMS or BPDC
        Fresh or already trained (then its width must match).
    """

    def __init__(self, net: Reservoir, readout: OnlineReadout) -> None:
        if not isinstance(readout, OnlineReadout):
            raise ReadoutError(f"OnlineTrainer needs an online readout (RLS, LMS, BPDC), got "
                               f"{type(readout).__name__}")
        cfg = net.config
        if net.stacked or cfg.paper_form or cfg.readout != "after" or cfg.feedback:
            raise ReadoutError("OnlineTrainer needs a single echo-state Reservoir with "
                               "readout='after' and feedback=False")
        if net.batch_size not in (None, 1):
            raise ReadoutError(f"OnlineTrainer trains batch 1, the state has batch "
                               f"{net.batch_size}: call net.reset_state()")
        if net.batch_size is None:
            net.reset_state()
        plan = net.general_plan()
        if plan is None:
            raise ReadoutError("OnlineTrainer runs the native kernel: the Reservoir must be on "
                               "CPU in float32/float64 with native=True")
        self.net, self.readout = net, readout
        R, O, M = net.n_inputs, net.n_outputs, net.n_reservoir
        self.n_in_feat = R if cfg.readout_inputs else 0
        readout.prepare(self.n_in_feat + M, O)
        dt = plan.val.dtype
        if readout.dtype != net.dtype:
            raise ReadoutError(f"readout dtype {readout.dtype} != reservoir dtype {net.dtype}")
        st = net.state
        self.z = np.zeros(R + O + M, dtype=dt)
        self.z[R + O:] = st.y_res[0, 0].numpy()
        self.xr, self.yn = np.empty(M, dtype=dt), np.empty(M, dtype=dt)
        self._u, self._d = np.empty(R, dtype=dt), np.empty(O, dtype=dt)
        self._plan = plan  # keeps the arrays the kernel reads alive
        w, xa, db, e, *rule = readout.kernel_args()
        self._pred = np.empty(O, dtype=dt)
        self._res = (plan.centre, plan.scale, plan.row_ptr, plan.col, plan.val, plan.order,
                     plan.gain[0], plan.bias[0], plan.leak, plan.act, self.n_in_feat, self.z,
                     self.xr, self.yn, self._pred)  # fmt: skip
        self._ro = (w, xa, db, e, *rule)
        self._step, self._table = self._address_table(dt)
        self._tdtype = net.dtype
        self._R, self._O = R, O
        self._ubuf, self._dbuf = torch.from_numpy(self._u), torch.from_numpy(self._d)
        self._uptr, self._dptr = self._u.ctypes.data, self._d.ctypes.data
        self.prediction = torch.from_numpy(self._pred)
        self.steps = 0

    def __reduce__(self):
        # the kernel reads this trainer's buffers by address: a copy (deepcopy, pickle) is a
        # new trainer on copies of the network and the readout, with this one's state
        return (_restore, (self.net, self.readout, self.z, self._pred, self.steps))

    def _address_table(self, dt: np.dtype) -> tuple:
        """The compiled ``online_step_at`` and the int64 table (layout ``TABLE``) of the
        addresses of every array it reads (``self._res``, ``self._ro``; kept alive by
        ``self``) and of its sizes and options."""
        (centre, scale, row_ptr, col, val, order, gain, bias, leak, act, n_in, z, xr, yn,
         pred) = self._res
        w, xa, db, e, rule, lr, eps, forgetting, P, pi, kv = self._ro
        self._floats = np.array([leak, lr, eps, forgetting], dtype=np.float64)
        arrays = dict(centre=centre, scale=scale, row_ptr=row_ptr, col=col, val=val,
                      order=order, gain=gain, bias=bias, z=z, xr=xr, yn=yn, pred=pred, w=w,
                      xa=xa, db=db, e=e, P=P, pi=pi, kv=kv, floats=self._floats)  # fmt: skip
        for name, a in arrays.items():  # the kernel views each as C-contiguous memory
            want = np.float64 if name == "floats" else \
                {"row_ptr": np.uint64, "col": col.dtype, "order": np.uint64}.get(name, dt)
            if (a.dtype != want and a.size) or not a.flags.c_contiguous or \
                    (name == "col" and a.dtype not in (np.uint16, np.uint32)):  # empty: never read
                raise ReadoutError(f"internal: {name} is not a C-contiguous {np.dtype(want)} "
                                   "array")  # pragma: no cover - built above
        sizes = dict(R=centre.shape[0], O=pred.shape[0], M=yn.shape[0], nnz=col.shape[0],
                     F1=xa.shape[0], nP=pi.shape[0], act=act, rule=rule, n_in_feat=n_in)
        if order.shape[0] != yn.shape[0] or row_ptr.shape[0] != yn.shape[0] + 1 or \
                P.shape != (pi.shape[0],) * 2:  # fmt: skip
            raise ReadoutError("internal: plan sizes do not match")  # pragma: no cover
        table = np.array([arrays[n].ctypes.data if n in arrays else int(sizes[n])
                          for n in TABLE], dtype=np.int64)  # fmt: skip
        assert tuple(FLOATS) == ("leak", "lr", "eps", "forgetting")
        ensure_helpers()
        f0 = dt.type(0.0)
        self._f0, self._c0 = f0, col.dtype.type(0)
        self._tab = int(table.ctypes.data)
        return online_step_at.entry(self._tab, 0, 0, f0, self._c0), table

    def _address(self, v, buf: torch.Tensor, ptr: int, name: str) -> int:
        """The address of ``v``'s memory for the kernel: a CPU tensor of the network's dtype
        with ``buf``'s number of entries, C-contiguous, is read in place (grad or not: it is
        only read); anything else is checked and copied into ``buf`` (at ``ptr``)."""
        if type(v) is torch.Tensor and v.dtype is self._tdtype and v.is_cpu \
                and v.numel() == buf.shape[0] and v.is_contiguous() and not v.is_neg():
            return v.data_ptr()
        self._fill(v, buf.numpy(), name)
        return ptr

    def _fill(self, v, buf: np.ndarray, name: str) -> None:
        if isinstance(v, torch.Tensor):
            if v.is_complex():
                raise DataError(f"{name} must be real, got {v.dtype}")
            v = v.detach()
            if v.layout is not torch.strided:
                v = v.to_dense()
            a = v.cpu().resolve_neg().numpy()
        else:
            a = np.asarray(v, dtype=buf.dtype)
        if a.shape != buf.shape:
            a = a.reshape(-1) if a.size == buf.size else a
            if a.shape != buf.shape:
                raise DataError(f"{name} must have shape {buf.shape}, got {a.shape}")
        buf[:] = a

    def step(self, u: TensorLike, d: TensorLike) -> torch.Tensor:
        """One sample: drive the reservoir with ``u``, update the readout towards ``d``.

        Parameters
        ----------
        u : (R,)
            Raw input.
        d : (O,)
            Desired output after this input.

        Returns
        -------
        torch.Tensor
            The a-priori prediction ``y = d - e`` ``(O,)`` (a buffer overwritten by the next
            step: clone it to keep it).

        Raises
        ------
        DataError
            NaN/inf or a wrong shape (nothing changed).
        """
        dt = self._tdtype
        if type(u) is torch.Tensor and type(d) is torch.Tensor and u.dtype is dt \
                and d.dtype is dt and u.is_cpu and d.is_cpu and u.numel() == self._R \
                and d.numel() == self._O and u.is_contiguous() and d.is_contiguous() \
                and not (u.is_neg() or d.is_neg()):  # fmt: skip
            code = self._step(self._tab, u.data_ptr(), d.data_ptr(), self._f0, self._c0)
        else:
            code = self._step(self._tab, self._address(u, self._ubuf, self._uptr, "u"),
                              self._address(d, self._dbuf, self._dptr, "d"), self._f0,
                              self._c0)  # fmt: skip
        if code:
            raise DataError(f"{'u' if code == 1 else 'd'} contains NaN or inf")
        self.steps += 1
        return self.prediction

    def run(self, u: TensorLike, y: TensorLike, *, washout: int = 0, epochs: int = 1,
            chunk: int = 1000, progress: bool | None = None, log_dir: str | Path | None = None,
            log_every: int = 1000) -> OnlineReadout:  # fmt: skip
        """Train on a whole series from the current state: the washout once, then ``epochs``
        passes over ``u[washout:]``, each from the state after the washout.

        Parameters
        ----------
        u : (T, R) or (T,)
            Raw inputs.
        y : (T, O) or (T,)
            Targets.
        washout : int
            Initial steps that only drive the reservoir (once).
        epochs : int
            Passes over ``u[washout:]``.
        chunk : int
            Steps per native call (paces the bar and the log).
        progress : bool, optional
            Show a tqdm bar (default: long runs only).
        log_dir : str or Path, optional
            TensorBoard folder.
        log_every : int
            Steps per logged point.

        Returns
        -------
        OnlineReadout
            The readout.

        ``log_dir``: TensorBoard scalar ``online/mse`` (a-priori, mean over ``log_every`` steps).
        """
        u = as_series(u, "u", self.net.n_inputs).to(self.net.dtype)
        y = as_series(y, "y", self.net.n_outputs).to(self.net.dtype)
        if y.shape[0] != u.shape[0]:
            raise DataError(f"u has {u.shape[0]} steps but y has {y.shape[0]}")
        washout = check_washout(washout, u.shape[0])
        if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
            raise DataError(f"epochs must be a positive int, got {epochs!r}")
        chunk = max(1, min(int(chunk), int(log_every)))
        O = self.net.n_outputs
        if washout:
            self._drive(u[:washout])
        start = self.z.copy()
        un, yn = u[washout:].numpy(), y[washout:].numpy()
        T = un.shape[0]
        sq = np.empty(T, dtype=self.z.dtype)
        with Progress(T * epochs, "online training", progress, log_dir) as bar:
            for ep in range(epochs):
                self.z[:] = start
                for s in range(0, T, chunk):
                    bad = online_run(un[s: s + chunk], yn[s: s + chunk], sq[s: s + chunk],
                                     *self._res, *self._ro)  # fmt: skip
                    if bad >= 0:  # as_series checked: cannot happen, kept as a guard
                        raise DataError(f"non-finite data at step {washout + s + bad}")
                    bar.update(min(chunk, T - s))
                    done = ep * T + s + min(chunk, T - s)
                    if bar.writer is not None and (done % log_every == 0 or s + chunk >= T):
                        bar.scalar("online/mse", float(sq[s: s + chunk].mean()) / O, done)
                self.steps += T
        return self.readout

    def _drive(self, u: torch.Tensor) -> None:
        """Run the reservoir on ``u`` without updates (the washout), from the trainer's state."""
        self._sync_net()
        self.net.run(u)
        R, O = self.net.n_inputs, self.net.n_outputs
        self.z[R + O:] = self.net.state.y_res[0, 0].numpy()

    def _sync_net(self) -> None:
        R, O = self.net.n_inputs, self.net.n_outputs
        x0 = torch.from_numpy(self.z[R:].copy()).to(self.net.dtype).view(1, 1, -1)
        x0[..., :O] = 0.0
        self.net.reset_state(1, x0=x0)

    def finish(self) -> OnlineReadout:
        """Install the readout into ``net`` (``set_readout``) and give it the trainer's state."""
        self._sync_net()
        self.net.set_readout(self.readout)
        return self.readout


def _restore(net: Reservoir, readout: OnlineReadout, z: np.ndarray, pred: np.ndarray,
             steps: int) -> OnlineTrainer:  # fmt: skip
    """A copy of a trainer (``OnlineTrainer.__reduce__``): new buffers, the same state."""
    tr = OnlineTrainer(net, readout)
    tr.z[:] = z
    tr._pred[:] = pred
    tr.steps = steps
    return tr

