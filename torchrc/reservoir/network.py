"""The recurrent reservoir network of the paper (section III, eqs. 2-5, Table I).

Dynamics (discrete time, eq. 2-3)::

    x(k+1) = W_net y(k) + W_in u(k)          (2)
    y(k)   = f(x(k))                          (3)
    y_i    = 1 / (1 + exp(-a_i x_i - b_i))    (4)  reservoir neurons (parametrised Fermi function)
    y_i    = x_i                                   output neurons (linear)
    x(k)   = (q_hat(k), x_{O+1}(k), ..., x_N(k))  (5)

The first ``O`` neurons are the outputs; they are linear, so the estimate ``q_hat`` feeds back into
the reservoir through the output->reservoir weights. The reservoir neurons ``O+1 .. N`` use eq. (4)
with a per-neuron gain ``a`` and bias ``b`` (adapted by intrinsic plasticity,
:class:`torchrc.optim.IntrinsicPlasticity`). Connections *into* the outputs are adapted by
:class:`torchrc.optim.BPDC`; all other connections are random and stay fixed.

Weight layout
-------------
One parameter ``weight = [W_in | W_net]`` of shape ``(K, N, P)`` acts on the *presynaptic vector*
``z(k) = [u_enc(k), y(k)]`` of size ``P = R + N`` (inputs first, then the ``O`` outputs, then the
``M = N - O`` reservoir neurons), so eq. (2) is ``x(k+1) = weight @ z(k)``. Rows are postsynaptic
neurons; views:

* ``w_out = weight[:, :O]`` ``(K, O, P)``: into the outputs ``[input->output | output->output |
  reservoir->output]`` (the part BPDC adapts),
* ``w_res = weight[:, O:]`` ``(K, M, P)``: into the reservoir ``[input->reservoir |
  output->reservoir | reservoir->reservoir]`` (fixed),
* ``W_in = weight[..., :R]`` ``(K, N, R)`` and ``W_net = weight[..., R:]`` ``(K, N, N)`` of eq. (2).

The boolean buffer ``mask`` (same shape; views ``mask_out``/``mask_res``) marks present
connections. Absent connections are exactly zero and BPDC never changes them.

Connectivity (Table I; "sparseness" = fraction of present connections, chosen as exactly
``round(p * rows * cols)`` connections per block, uniformly at random; weights uniform in
``[-range, range]``)::

    input->reservoir      0.2   0.1
    input->output         1.0   0.1
    reservoir->reservoir  0.02  0.02
    reservoir->output     0.2   0.1
    output->reservoir     0.2   0.1
    output->output        0.0   (0.1)   not in Table I: absent by default

Several networks at once
------------------------
``Reservoir(seeds=[0, 1, 2])`` holds ``K = 3`` independent networks in one module: every parameter
and buffer has a leading network dimension ``K`` (``K = 1`` for ``Reservoir(seed=0)``), the state
is ``(K, B, N)`` and one batched computation steps all of them. Network ``k`` is bitwise the
network ``Reservoir(seed=seeds[k])`` would build, and (up to float rounding of the batched matrix
products) trains and predicts like it; :meth:`Reservoir.select` extracts it as a single network.
A *stacked* module (built with ``seeds=``) returns signals with the ``K`` dimension; a single one
(built with ``seed=``) returns them without it.

Fast path
---------
On CPU in float32/float64 the steps run in a small compiled kernel (:mod:`torchrc.reservoir.native`) instead
of PyTorch ops: the fixed rows into the reservoir (98 % zeros) as CSR (:mod:`torchrc.reservoir.sparse`), the
adapted rows into the outputs dense, straight from ``weight``. It computes the same equations;
results equal the PyTorch path to float rounding (``tests/test_batched.py``, float64). The PyTorch
path (one dense ``bmm`` over ``[W_in | W_net]``, the implementation before the kernel) is the
reference; it is used off CPU, with ``native=False``, with ``TORCHRC_NATIVE=0`` or without a C
compiler. :func:`torchrc.reservoir.online.run_epoch` additionally fuses whole training cycles (steps +
BPDC + IP) into one kernel call, and ``forward``/``predict`` run a batch-1 sequence in one call.
Measured with ``python scripts/bench_reservoir.py --compile`` (2-core shared CPU, 1 thread, best
of 5; noisy, compare within a column)::

    one forward step, batch 1, us            f32 K=1   f32 K=16   f64 K=1   f64 K=16
    dense bmm (reference)                       46        819       101       1520
    ELL (padded gather) + dense out rows       105       1240        94       1286
    ELL, torch.compile (compile 2-7 s warm)     74        686       130       1050
    torch sparse CSR mv + dense out rows        35        209        26        264
    kernel (dense out rows + CSR), per call     17        282        17        207
    kernel, sequence (forward), per step       8.7        110       6.3        107

    training step (step + BPDC + IP), us per step per network
    PyTorch per-step loop                      147         62       219        114
    fused kernel (run_epoch)                   9.0        9.0       9.7        9.5

CSR won: it stores only the ~7.7k nonzeros of the fixed rows (ELL pads rows of 6-25 entries to
25 and its torch gathers are slow; dense reads 34x more weights), and inside the kernel the
per-step dispatch cost disappears. ``torch.compile`` fuses the ELL step but a compiled call still
costs ~40-100 us on this CPU (the first, cold compile ~45 s), more than the whole kernel step. float64 costs about the same as
float32 in the kernel and ~2x in PyTorch; after 100 paper epochs float32 and float64 training
differ by 2e-5 (relative, output weights) and 0.006 mm in eq. (6) error, so float32 stays the
default. The kernel's sparse layout is built lazily and rebuilt when ``weight`` or ``mask`` is
written in place by anything but BPDC (version counters) or a tensor is replaced.

Input encoding
--------------
A fixed affine encoding ``u_enc = (u - input_centre) / input_scale`` (buffers ``(R,)``, identity by
default, see :meth:`Reservoir.set_input_encoding`) is applied to every input before ``W_in``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torch import nn

from torchrc.data.inputs import as_inputs
from torchrc.reservoir import native
from torchrc.reservoir.sparse import fixed_rows

__all__ = [
    "CONNECTIONS",
    "TABLE_I_INIT_RANGE",
    "TABLE_I_SPARSENESS",
    "Reservoir",
    "StepTrace",
]

#: Names of the connection blocks, in the order they are drawn from the generator.
CONNECTIONS = (
    "input_output",
    "output_output",
    "reservoir_output",
    "input_reservoir",
    "output_reservoir",
    "reservoir_reservoir",
)

#: Fraction of present connections per block (Table I); output->output is not in Table I: absent.
TABLE_I_SPARSENESS = {
    "input_reservoir": 0.2,
    "input_output": 1.0,
    "reservoir_reservoir": 0.02,
    "reservoir_output": 0.2,
    "output_reservoir": 0.2,
    "output_output": 0.0,
}

#: Half-width of the uniform weight initialisation per block (Table I; output->output: our choice).
TABLE_I_INIT_RANGE = {
    "input_reservoir": 0.1,
    "input_output": 0.1,
    "reservoir_reservoir": 0.02,
    "reservoir_output": 0.1,
    "output_reservoir": 0.1,
    "output_output": 0.1,
}

SeedLike = int | torch.Generator


class _State:
    """Mutable dynamic state of a Reservoir (not a buffer: it is not saved in the state_dict).

    ``x_out`` (K, B, O) and ``err`` are tensors. ``x_res``/``y_res`` (K, B, M) are tensors, or,
    after a step of the compiled kernel, views of its result buffer made on first access
    (``result``, a :class:`torchrc.reservoir.native.Result`; the next kernel step reads ``y_res`` straight
    from it, so a step makes no views it does not need).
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


class _Fast:
    """Cache of the compiled kernel's :class:`torchrc.reservoir.native.Plan` (never saved or copied).

    ``weight`` and ``mask`` are the tensors the plan was built from; ``key`` is
    ``(weight._version, mask._version, weight.requires_grad, native)`` at that time. BPDC's own
    in-place updates touch only rows ``:O`` of ``weight`` and move ``key`` along
    (:meth:`Reservoir._outputs_updated`); any other in-place write to ``weight`` or ``mask``
    changes a version, so the plan (with its CSR of the fixed rows) is rebuilt. Replacing a tensor
    (``.to()``, ``load_state_dict``, attribute assignment) drops the cache.
    """

    __slots__ = ("key", "mask", "plan", "weight")

    def __init__(self) -> None:
        self.plan = self.key = self.weight = self.mask = None

    def __deepcopy__(self, memo):  # the plan holds raw pointers: a copy rebuilds its own
        return _Fast()

    def __getstate__(self):
        return None

    def __setstate__(self, state) -> None:
        self.__init__()


#: Tensors the compiled kernel points into (assigning one of them drops the plan).
_PLAN_TENSORS = frozenset({"weight", "gain", "bias", "mask", "input_centre", "input_scale"})


class StepTrace:
    """What one step of :class:`Reservoir` recorded for the non-gradient optimizers.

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

    def __repr__(self) -> str:
        return f"StepTrace(index={self.index}, K, B = {tuple(self.out.shape[:2])})"


def _rows(t: torch.Tensor) -> torch.Tensor:
    """``t`` (K, B, W) if its rows are evenly strided with unit last stride, else a copy."""
    if t.stride(2) == 1 and t.stride(0) == t.shape[1] * t.stride(1):
        return t
    return t.contiguous()


def _generator(seed: SeedLike) -> torch.Generator:
    if isinstance(seed, torch.Generator):
        return seed
    if isinstance(seed, (bool, float)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int or a torch.Generator, got {seed!r}")
    return torch.Generator().manual_seed(int(seed))


def _merge(name: str, given: Mapping | None, defaults: Mapping, lo: float, hi: float) -> dict:
    out = dict(defaults)
    for key, val in dict(given or {}).items():
        if key not in defaults:
            raise ValueError(f"unknown {name} key {key!r}; expected one of {sorted(defaults)}")
        val = float(val)
        if not (lo <= val <= hi):
            raise ValueError(f"{name}[{key!r}] must lie in [{lo}, {hi}], got {val}")
        out[key] = val
    return out


class Reservoir(nn.Module):
    """Reservoir network with linear output neurons, eqs. (2)-(5), connectivity of Table I.

    Parameters
    ----------
    n_inputs : int
        ``R``, input width (12: ``u = [o_left, o_right, e_left, e_right]``).
    n_outputs : int
        ``O``, number of (linear) output neurons = joint angles (15).
    n_reservoir : int
        ``M``, number of Fermi reservoir neurons (500); ``N = O + M``.
    sparseness, init_range : mapping, optional
        Per-block overrides of :data:`TABLE_I_SPARSENESS` (fraction present, in [0, 1]) and
        :data:`TABLE_I_INIT_RANGE` (half-width of the uniform init); keys in :data:`CONNECTIONS`.
    seed : int or torch.Generator
        Seed of a single network. Weights are drawn from this generator; it then keeps drawing the
        random states of :meth:`reset_state`. Same seed -> identical network.
    seeds : sequence of int or torch.Generator, optional
        Build a *stacked* module of ``K = len(seeds)`` independent networks instead (see module
        docstring); overrides ``seed``.
    state_range : float
        :meth:`reset_state` draws every activation ``x_i`` i.i.d. uniform in
        ``[-state_range, state_range]`` (default 0.1).
    settle_steps : int
        Steps on the first sample before :meth:`predict` records outputs (default 30).
    predict_seed : int
        Seed of the (fixed) random start state used by :meth:`predict`, so predictions are
        deterministic.
    dtype, device
        Of parameters and buffers (default: torch's default dtype, CPU). ``.to()`` works as usual.
    native : bool
        Use the compiled kernel of :mod:`torchrc.reservoir.native` for steps on CPU in float32/float64
        (default True; falls back to PyTorch ops when it is unavailable). Same results to float
        rounding; see "Fast path" in the module docstring.

    Attributes
    ----------
    weight : Parameter (K, N, P)
        ``[W_in | W_net]`` of eq. (2); rows ``:O`` (``w_out``) are adapted by BPDC, the rest is
        fixed. ``requires_grad=False``: training is non-gradient.
    gain, bias : Parameter (K, M)
        ``a`` and ``b`` of eq. (4) (IP), initialised to 1 and 0.
    mask : bool buffer (K, N, P)
        Present connections (views ``mask_out``, ``mask_res``).
    input_centre, input_scale : buffers (R,)
        Fixed affine input encoding.
    """

    def __init__(
        self,
        n_inputs: int = 12,
        n_outputs: int = 15,
        n_reservoir: int = 500,
        *,
        sparseness: Mapping[str, float] | None = None,
        init_range: Mapping[str, float] | None = None,
        seed: SeedLike = 0,
        seeds: Sequence[SeedLike] | None = None,
        state_range: float = 0.1,
        settle_steps: int = 30,
        predict_seed: int = 0,
        dtype: torch.dtype | None = None,
        device=None,
        native: bool = True,
    ) -> None:
        super().__init__()
        for name, val in (
            ("n_inputs", n_inputs),
            ("n_outputs", n_outputs),
            ("n_reservoir", n_reservoir),
        ):
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
                raise ValueError(f"{name} must be a positive int, got {val!r}")
        if not (np.isfinite(state_range) and state_range >= 0):
            raise ValueError(f"state_range must be finite and >= 0, got {state_range}")
        if settle_steps < 0:
            raise ValueError(f"settle_steps must be >= 0, got {settle_steps}")
        self.n_inputs, self.n_outputs, self.n_reservoir = (
            int(n_inputs),
            int(n_outputs),
            int(n_reservoir),
        )
        self.sparseness = _merge("sparseness", sparseness, TABLE_I_SPARSENESS, 0.0, 1.0)
        self.init_range = _merge("init_range", init_range, TABLE_I_INIT_RANGE, 0.0, float("inf"))
        self.stacked = seeds is not None
        seed_list = list(seeds) if self.stacked else [seed]
        if not seed_list:
            raise ValueError("seeds must name at least one network")
        self.seeds = [s if isinstance(s, torch.Generator) else int(s) for s in seed_list]
        self.state_range = float(state_range)
        self.settle_steps = int(settle_steps)
        self.predict_seed = int(predict_seed)
        self.native = bool(native)
        self._fast = _Fast()

        dtype = dtype or torch.get_default_dtype()
        self._generators = [_generator(s) for s in self.seeds]
        w_out, w_res, m_out, m_res = zip(*(self._draw(g) for g in self._generators))
        kw = {"dtype": dtype, "device": device}
        K, M, R = len(self.seeds), self.n_reservoir, self.n_inputs
        weight = torch.cat((torch.stack(w_out), torch.stack(w_res)), dim=1)
        self.weight = nn.Parameter(weight.to(**kw), requires_grad=False)
        self.gain = nn.Parameter(torch.ones(K, M, **kw), requires_grad=False)
        self.bias = nn.Parameter(torch.zeros(K, M, **kw), requires_grad=False)
        self.register_buffer(
            "mask", torch.cat((torch.stack(m_out), torch.stack(m_res)), dim=1).to(device=device)
        )
        self.register_buffer("input_centre", torch.zeros(R, **kw))
        self.register_buffer("input_scale", torch.ones(R, **kw))
        self._clear_state()

    # ------------------------------------------------------------------ construction
    def _draw(self, g: torch.Generator):
        """Masks and initial weights of one network, drawn in the fixed order of CONNECTIONS."""
        R, O, M = self.n_inputs, self.n_outputs, self.n_reservoir
        rows = {"output": O, "reservoir": M}
        cols = {
            "input": slice(0, R),
            "output": slice(R, R + O),
            "reservoir": slice(R + O, R + O + M),
        }
        P = R + O + M
        w = {
            "output": torch.zeros(O, P, dtype=torch.float64),
            "reservoir": torch.zeros(M, P, dtype=torch.float64),
        }
        m = {
            "output": torch.zeros(O, P, dtype=torch.bool),
            "reservoir": torch.zeros(M, P, dtype=torch.bool),
        }
        for name in CONNECTIONS:
            pre, post = name.split("_")
            n_rows, sl = rows[post], cols[pre]
            n_cols = sl.stop - sl.start
            n = n_rows * n_cols
            n_on = round(self.sparseness[name] * n)
            mask = torch.zeros(n, dtype=torch.bool)
            mask[torch.randperm(n, generator=g)[:n_on]] = True
            mask = mask.view(n_rows, n_cols)
            val = (
                torch.rand(n_rows, n_cols, generator=g, dtype=torch.float64) * 2 - 1
            ) * self.init_range[name]
            m[post][:, sl] = mask
            w[post][:, sl] = val * mask
        return w["output"], w["reservoir"], m["output"], m["reservoir"]

    def select(self, k: int) -> Reservoir:
        """Network ``k`` of a stacked module as a single (unstacked) :class:`Reservoir` (a copy).

        Weights, gain/bias, masks and input encoding are copied; the copy's state generator is
        seeded afresh from ``seeds[k]`` (0 if that seed was a Generator). Its state is empty.
        """
        if not (-self.n_networks <= k < self.n_networks):
            raise ValueError(f"network index {k} out of range for {self.n_networks} networks")
        k = k % self.n_networks
        seed = self.seeds[k]
        net = Reservoir(
            self.n_inputs,
            self.n_outputs,
            self.n_reservoir,
            sparseness=self.sparseness,
            init_range=self.init_range,
            seed=seed if isinstance(seed, int) else 0,
            state_range=self.state_range,
            settle_steps=self.settle_steps,
            predict_seed=self.predict_seed,
            dtype=self.dtype,
            device=self.device,
            native=self.native,
        )
        sd = {
            n: (t[k : k + 1] if t.ndim and n not in ("input_centre", "input_scale") else t)
            for n, t in self.state_dict().items()
        }
        net.load_state_dict(sd)
        return net

    # ------------------------------------------------------------------ properties
    @property
    def n_networks(self) -> int:
        """``K``, the number of independent networks held."""
        return len(self.seeds)

    @property
    def n_neurons(self) -> int:
        """``N = O + M``."""
        return self.n_outputs + self.n_reservoir

    @property
    def dtype(self) -> torch.dtype:
        return self.weight.dtype

    @property
    def device(self) -> torch.device:
        return self.weight.device

    @property
    def has_output_feedback(self) -> bool:
        """Whether output->output connections exist (then BPDC's backpropagated term is used)."""
        return self.sparseness["output_output"] > 0

    @property
    def W_in(self) -> torch.Tensor:
        """``(K, N, R)`` input weights of eq. (2) (a view of ``weight``)."""
        return self.weight[..., : self.n_inputs]

    @property
    def W_net(self) -> torch.Tensor:
        """``(K, N, N)`` neuron-to-neuron weights of eq. (2) (a view); [outputs, reservoir]."""
        return self.weight[..., self.n_inputs :]

    @property
    def w_out(self) -> torch.Tensor:
        """``(K, O, P)`` weights into the outputs (a view of ``weight``; what BPDC adapts)."""
        return self.weight[:, : self.n_outputs]

    @property
    def w_res(self) -> torch.Tensor:
        """``(K, M, P)`` fixed weights into the reservoir (a view of ``weight``)."""
        return self.weight[:, self.n_outputs :]

    @property
    def mask_out(self) -> torch.Tensor:
        """``(K, O, P)`` present connections into the outputs (a view of ``mask``)."""
        return self.mask[:, : self.n_outputs]

    @property
    def mask_res(self) -> torch.Tensor:
        """``(K, M, P)`` present connections into the reservoir (a view of ``mask``)."""
        return self.mask[:, self.n_outputs :]

    @property
    def x(self) -> torch.Tensor | None:
        """Current activations ``x(k)``, ``(K, B, N)``; None before the first reset."""
        st = self._st
        return None if st.x_out is None else torch.cat((st.x_out, st.x_res), dim=-1)

    @property
    def y(self) -> torch.Tensor | None:
        """Current activities ``y(k) = f(x(k))``, ``(K, B, N)``; None before the first reset."""
        st = self._st
        return None if st.x_out is None else torch.cat((st.x_out, st.y_res), dim=-1)

    @property
    def last_step(self) -> StepTrace | None:
        """The :class:`StepTrace` of the most recent step (what BPDC and IP read)."""
        return self._st.trace

    @property
    def batch_size(self) -> int | None:
        """``B`` of the current state (None before the first reset)."""
        x_out = self._st.x_out
        return None if x_out is None else x_out.shape[1]

    def extra_repr(self) -> str:
        s = f"R={self.n_inputs}, O={self.n_outputs}, M={self.n_reservoir}"
        return s + (f", seeds={self.seeds}" if self.stacked else f", seed={self.seeds[0]}")

    # ------------------------------------------------------------------ input encoding
    def set_input_encoding(self, centre=None, scale=None) -> None:
        """Set the fixed affine encoding ``u_enc = (u - centre) / scale`` (each ``(R,)`` or scalar).

        ``None`` leaves that part unchanged. ``scale`` must be finite and positive.
        """
        for name, val, buf in (
            ("centre", centre, self.input_centre),
            ("scale", scale, self.input_scale),
        ):
            if val is None:
                continue
            t = torch.as_tensor(val, dtype=buf.dtype, device=buf.device).expand_as(buf)
            if not torch.isfinite(t).all():
                raise ValueError(f"input encoding {name} contains NaN or inf")
            if name == "scale" and not (t > 0).all():
                raise ValueError(f"input encoding scale must be > 0, got {t.tolist()}")
            buf.copy_(t)

    def encode(self, u: torch.Tensor) -> torch.Tensor:
        """``(..., R) -> (..., R)``: ``(u - input_centre) / input_scale``."""
        return (u - self.input_centre) / self.input_scale

    # ------------------------------------------------------------------ state
    def _clear_state(self) -> None:
        # A plain object, so hot-path updates bypass nn.Module.__setattr__.
        self._st = _State()

    def _apply(self, fn, recurse=True):  # keeps the state on the module's device/dtype
        super()._apply(fn, recurse)
        self._fast = _Fast()
        st = self._st
        for name in ("x_out", "x_res", "y_res", "err"):
            if getattr(st, name) is not None:
                setattr(st, name, fn(getattr(st, name)))
        st.trace = None
        return self

    def _load_from_state_dict(self, *args, **kwargs):  # new weights: rebuild the sparse layout
        super()._load_from_state_dict(*args, **kwargs)
        self._fast = _Fast()

    # ------------------------------------------------------------------ fast path
    def __setattr__(self, name, value):
        super().__setattr__(name, value)
        if name in _PLAN_TENSORS:
            self._fast = _Fast()

    def _plan(self):
        """The compiled kernel's :class:`~torchrc.reservoir.native.Plan` for the current tensors, or None.

        None (use PyTorch ops) when ``native=False``, off CPU, for dtypes other than float32/64,
        when ``weight`` requires grad, or without a compiler. See :class:`_Fast` for when it is
        rebuilt.
        """
        fast = self._fast
        w = fast.weight
        if w is not None and fast.key == (w._version, fast.mask._version, w.requires_grad,
                                          self.native):  # fmt: skip
            return fast.plan
        return self._build_plan()

    def _build_plan(self):
        w, mask, fast = self.weight, self.mask, self._fast
        fast.plan = None
        lib = None
        if self.native and w.device.type == "cpu" and not w.requires_grad:
            lib = native.load(w.dtype)
        parts = (w, self.gain, self.bias, self.input_centre, self.input_scale)
        if lib is not None and all(t.is_contiguous() for t in parts):
            O = self.n_outputs
            fast.plan = native.Plan(
                lib,
                w,
                mask[:, :O].to(w.dtype).contiguous(),
                mask[:, :O].any(dim=1).to(w.dtype).contiguous(),
                fixed_rows(w[:, O:]),
                self.gain,
                self.bias,
                self.input_centre,
                self.input_scale,
                self.n_inputs,
            )
        fast.weight, fast.mask = w, mask
        fast.key = (w._version, mask._version, w.requires_grad, self.native)
        return fast.plan

    def _outputs_updated(self, version_before: int) -> None:
        """BPDC's note after writing only rows ``:O`` of ``weight`` in place (from version
        ``version_before``): the CSR of the fixed rows is still valid."""
        fast = self._fast
        if fast.key is not None and fast.key[0] == version_before:
            fast.key = (self.weight._version, *fast.key[1:])

    def reset_state(self, batch: int = 1, generator=None) -> torch.Tensor:
        """Re-initialise the state randomly (as the paper does at the start of every epoch).

        Every activation ``x_i(0)`` (outputs and reservoir) is drawn i.i.d. uniform in
        ``[-state_range, state_range]``; ``y = f(x)``. Network ``k`` draws its ``(B, N)`` block from
        its own generator (``generator[k]``), so a stacked network starts exactly like the same seed
        alone. The recorded error is cleared (the first step has no ``e(k)``).

        Parameters
        ----------
        batch : int
            ``B``, independent copies of the state per network (they share the weights).
        generator : torch.Generator or sequence of K generators, optional
            Default: the module's own per-network generators (seeded by ``seed``/``seeds``).

        Returns
        -------
        x : (K, B, N) initial activations (also :attr:`x`).
        """
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ValueError(f"batch must be a positive int, got {batch!r}")
        K, N, O = self.n_networks, self.n_neurons, self.n_outputs
        if generator is None:
            gens = self._generators
        elif isinstance(generator, torch.Generator):
            gens = [generator] * K
        else:
            gens = list(generator)
            if len(gens) != K:
                raise ValueError(f"need one generator per network ({K}), got {len(gens)}")
        r = self.state_range
        x = torch.stack(
            [(torch.rand(batch, N, generator=g, dtype=torch.float64) * 2 - 1) * r for g in gens]
        )
        x = x.to(dtype=self.dtype, device=self.device)
        st = self._st
        st.x_out = x[..., :O].contiguous()
        st.x_res = x[..., O:].contiguous()
        st.y_res = torch.sigmoid(self.gain.unsqueeze(1) * st.x_res + self.bias.unsqueeze(1))
        st.err = None
        st.trace = None
        return x

    # ------------------------------------------------------------------ dynamics
    def _advance(
        self,
        u_enc: torch.Tensor,
        target: torch.Tensor | None = None,
        *,
        encode: bool = False,
        check: bool = False,
    ) -> torch.Tensor:
        """One step of eqs. (2)-(4) without validation (the hot path).

        u_enc (B, R) or (K, B, R), already encoded (raw with ``encode=True``); target (B, O) or
        (K, B, O) or None. ``check``: raise ValueError (and leave the state alone) if the input
        has NaN/inf. Returns x_O(k+1) (K, B, O) and records a :class:`StepTrace`.
        Runs in the compiled kernel when :meth:`_plan` has one, else in PyTorch ops (the
        reference: one dense ``bmm`` over ``[W_in | W_net]``).
        """
        st = self._st
        x_out = st.x_out
        plan = None if u_enc.requires_grad or u_enc.dtype != x_out.dtype else self._plan()
        if plan is not None:
            out, result = plan.step(
                u_enc.contiguous(), encode, check, _rows(x_out), st.result or _rows(st.y_res),
                torch.get_num_threads(),
            )  # fmt: skip
            if result is None:
                raise ValueError("u contains NaN or inf")
            err = None if target is None else out - target
            st.index += 1
            st.trace = StepTrace(None, out, None, None, err, st.err, st.index, result)
            st.x_out, st.err, st.result = out, err, result
            return out
        if check and not torch.isfinite(u_enc).all():
            raise ValueError("u contains NaN or inf")
        if encode:
            u_enc = self.encode(u_enc)
        if u_enc.ndim == 2:
            u_enc = u_enc.expand(x_out.shape[0], x_out.shape[1], u_enc.shape[1])
        z = torch.cat((u_enc, x_out, st.y_res), dim=-1)  # z(k) = [u(k), y(k)]
        x = torch.bmm(z, self.weight.transpose(1, 2))  # eq. (2): x(k+1) = [W_in | W_net] z(k)
        O = x_out.shape[2]
        out, x_res = x[..., :O], x[..., O:]  # x_O(k+1) = q_hat (linear), reservoir input
        y_res = torch.addcmul(self.bias.unsqueeze(1), self.gain.unsqueeze(1), x_res)
        y_res = y_res.sigmoid_()
        err = None if target is None else out - target
        st.index += 1
        st.trace = StepTrace(z, out, x_res, y_res, err, st.err, st.index)
        st.x_out, st.err, st.result, st._x_res, st._y_res = out, err, None, x_res, y_res
        return out

    def _as_signal(
        self, v, name: str, width: int, max_ndim: int, finite: bool = True
    ) -> torch.Tensor:
        if not isinstance(v, torch.Tensor):
            try:
                v = torch.as_tensor(np.asarray(v, dtype=np.float64))
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"{name} must be a float tensor or array, got {type(v).__name__}"
                ) from exc
        if v.ndim < 1 or v.ndim > max_ndim or v.shape[-1] != width:
            raise ValueError(
                f"{name} must have shape (..., {width}) with at most {max_ndim} dims "
                f"(last dim = {width}), got {tuple(v.shape)}"
            )
        w = self._parameters["weight"]
        if v.dtype != w.dtype or v.device != w.device:
            v = v.to(dtype=w.dtype, device=w.device)
        if not finite:  # the caller checks (e.g. the compiled kernel, while encoding)
            return v
        if v.device.type == "cpu" and v.dtype in (torch.float32, torch.float64):
            ok = np.isfinite(v.detach().numpy()).all()  # cheaper than two torch ops
        else:
            ok = torch.isfinite(v).all()
        if not ok:
            raise ValueError(f"{name} contains NaN or inf")
        return v

    def _batch_of(self, v: torch.Tensor, name: str, per_step_ndim: int) -> int:
        """Batch size of a per-step signal of ``per_step_ndim`` dims: (W,), (B, W), (K, B, W)."""
        if per_step_ndim == 3:
            if not self.stacked:
                raise ValueError(
                    f"{name}: a (K, B, W) signal needs a stacked Reservoir (seeds=...)"
                )
            if v.shape[-3] != self.n_networks:
                raise ValueError(
                    f"{name}: network dimension {v.shape[-3]} != number of networks "
                    f"{self.n_networks}"
                )
        return 1 if per_step_ndim == 1 else v.shape[-2]

    def _ensure_state(self, batch: int) -> None:
        current = self.batch_size
        if current is None:
            self.reset_state(batch)
        elif current != batch:
            raise ValueError(
                f"input batch {batch} does not match the state batch {current}; "
                f"call reset_state(batch={batch})"
            )

    def _shape_out(self, out: torch.Tensor, unbatched: bool) -> torch.Tensor:
        """(..., K, B, O) -> public shape: drop K for a single network, B for unbatched input."""
        if unbatched:
            if self.stacked:
                return out.select(-2, 0)
            return out.view(out.shape[-1]) if out.ndim == 3 else out[..., 0, 0, :]
        return out if self.stacked else out.select(-3, 0)

    def step(self, u, target=None) -> torch.Tensor:
        """One time step ``k -> k+1`` of eqs. (2)-(4); optionally records the output error.

        Parameters
        ----------
        u : (R,), (B, R) or, stacked, (K, B, R)
            Raw input ``u(k)`` (encoded internally); ``(R,)`` and ``(B, R)`` go to all networks.
        target : like the output, optional
            Desired output ``d(k+1)``. When given, the module records ``e(k+1) = q_hat(k+1) - d``
            in :attr:`last_step`, which :class:`torchrc.optim.BPDC` reads. This is how the target
            reaches the optimizer.

        Returns
        -------
        q_hat : (O,), (B, O) or, stacked, (K, O) / (K, B, O)
            Output activations ``x_1..O(k+1)``. Starts from a random state (:meth:`reset_state`)
            if none exists.
        """
        u = self._as_signal(u, "u", self.n_inputs, 3, finite=False)  # _advance checks
        batch = self._batch_of(u, "u", u.ndim)
        if target is not None:
            target = self._as_signal(target, "target", self.n_outputs, 3)
            if target.ndim >= 2 and target.shape[-2] != batch:
                raise ValueError(f"target batch {target.shape[-2]} != input batch {batch}")
            self._batch_of(target, "target", target.ndim)
            if target.ndim == 1:
                target = target.unsqueeze(0)
        self._ensure_state(batch)
        out = self._advance(u if u.ndim > 1 else u.unsqueeze(0), target, encode=True, check=True)
        return self._shape_out(out, u.ndim == 1)

    def forward(self, u_seq) -> torch.Tensor:
        """Run a whole input sequence from the current state (eqs. 2-4, one step per sample).

        Parameters
        ----------
        u_seq : (T, R), (T, B, R) or, stacked, (T, K, B, R)
            Raw inputs; ``(T, R)``/``(T, B, R)`` are shared by all networks of a stacked module.

        Returns
        -------
        q_hat : (T, O), (T, B, O) or, stacked, (T, K, O) / (T, K, B, O)
            Output activations after each step. The state continues from where it was (a random
            reset if there is none); call :meth:`reset_state` to start afresh.
        """
        u_seq = self._as_signal(u_seq, "u_seq", self.n_inputs, 4)
        if u_seq.ndim < 2:
            raise ValueError(
                f"u_seq must have a time dimension (T, ..., {self.n_inputs}), "
                f"got {tuple(u_seq.shape)}"
            )
        unbatched = u_seq.ndim == 2
        if unbatched:
            u_seq = u_seq.unsqueeze(1)
        batch = self._batch_of(u_seq, "u_seq", u_seq.ndim - 1)
        self._ensure_state(batch)
        out = self._run(self.encode(u_seq))  # (T, K, B, O)
        return self._shape_out(out, unbatched)

    def _run(self, u_enc: torch.Tensor) -> torch.Tensor:
        """Steps over encoded inputs (T, B, R) or (T, K, B, R) -> outputs (T, K, B, O).

        A shared batch-1 sequence runs in one kernel call (:meth:`_run_sequence`); otherwise one
        :meth:`_advance` per sample. Both leave the same state and last-step trace.
        """
        plan = None
        if u_enc.ndim == 3 and u_enc.shape[1] == 1 and not u_enc.requires_grad:
            plan = self._plan() if u_enc.dtype == self._st.x_out.dtype else None
        if plan is not None:
            return self._run_sequence(plan, u_enc[:, 0].contiguous())
        return torch.stack([self._advance(u_t) for u_t in u_enc])

    def _run_sequence(self, plan, u: torch.Tensor) -> torch.Tensor:
        """u (T, R) encoded, batch-1 state -> (T, K, 1, O), T steps in one kernel call."""
        st = self._st
        K, O, M = self.n_networks, self.n_outputs, self.n_reservoir
        T = u.shape[0]
        x_out = st.x_out.reshape(K, O).clone()
        x_res, y_res = st.x_res.reshape(K, M).clone(), st.y_res.reshape(K, M).clone()
        outs = x_out.new_empty(T, K, 1, O)
        unused = torch.zeros(K, 6, dtype=torch.float64)  # no learning: no hyper-parameters
        _, z_last = plan.cycle(
            u, None, x_out, x_res, y_res, x_out, unused, None, None, unused, (1.0, 1.0, 1.0),
            False, torch.get_num_threads(), outs,
        )  # fmt: skip
        st.x_out, st.x_res, st.y_res = x_out.view(K, 1, O), x_res.view(K, 1, M), y_res.view(K, 1, M)
        st.index += T
        err_prev = st.err if T == 1 else None
        st.err = None
        st.trace = StepTrace(z_last.view(K, 1, -1), st.x_out, st.x_res, st.y_res, None, err_prev,
                             st.index)  # fmt: skip
        return outs

    # ------------------------------------------------------------------ protocol
    def _save_state(self):
        saved, self._st = self._st, _State()
        self._st.index = saved.index
        return saved

    def _restore_state(self, saved) -> None:
        saved.index = max(saved.index, self._st.index)  # keep the step counter monotonic
        self._st = saved

    @torch.no_grad()
    def predict(self, targets, offsets) -> torch.Tensor:
        """The model protocol of :mod:`torchrc.models`: joint angles for a target sequence.

        Builds ``u = [o_left, o_right, e_left, e_right]`` with :func:`torchrc.data.inputs.as_inputs`,
        then the protocol of :func:`torchrc.models.run_recurrent`: reset to the fixed random state of
        ``predict_seed``, settle ``settle_steps`` steps on the first sample, one step per sample.
        The training state is saved and restored, so predicting never disturbs training.

        Parameters
        ----------
        targets : (T, 2, 3)
        offsets : (T, 2, 3) or (2, 3)

        Returns
        -------
        q_hat : (T, O) tensor
            In the module's dtype, no grad. Stacked: (K, T, O), ``q_hat[k]`` is network k.
        """
        u = as_inputs(targets, offsets, dtype=self.dtype, device=self.device)
        if u.shape[-1] != self.n_inputs:
            raise ValueError(
                f"predict builds {u.shape[-1]} inputs but the network has n_inputs={self.n_inputs}"
            )
        saved = self._save_state()
        try:
            gens = [
                torch.Generator().manual_seed(self.predict_seed) for _ in range(self.n_networks)
            ]
            u_enc = self.encode(u).unsqueeze(1)  # (T, 1, R)
            # run_recurrent's protocol (reset, settle on u[0], one step per sample), with the
            # settling and the sequence each in one call of _run (one kernel call on CPU)
            self.reset_state(1, generator=gens)
            if self.settle_steps:
                self._run(u_enc[:1].expand(self.settle_steps, 1, u_enc.shape[-1]))
            out = self._run(u_enc)  # (T, K, 1, O)
        finally:
            self._restore_state(saved)
        out = out[:, :, 0]
        return out.transpose(0, 1).contiguous() if self.stacked else out[:, 0].contiguous()
