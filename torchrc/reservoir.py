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

Input encoding
--------------
A fixed affine encoding ``u_enc = (u - input_centre) / input_scale`` (buffers ``(R,)``, identity by
default, see :meth:`Reservoir.set_input_encoding`) is applied to every input before ``W_in``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from torchrc.models import as_inputs, run_recurrent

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
    """Mutable dynamic state of a Reservoir (not a buffer: it is not saved in the state_dict)."""

    __slots__ = ("err", "index", "trace", "x_out", "x_res", "y_res")

    def __init__(self) -> None:
        self.x_out = self.x_res = self.y_res = self.err = self.trace = None
        self.index = 0


@dataclass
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
        ``e(k)`` recorded by the previous step; None after a reset or a step without target.
    index : int
        running step counter of the module (for diagnostics).
    """

    pre: torch.Tensor
    out: torch.Tensor
    x_res: torch.Tensor
    y_res: torch.Tensor
    err: torch.Tensor | None
    err_prev: torch.Tensor | None
    index: int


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
        st = self._st
        for name in ("x_out", "x_res", "y_res", "err"):
            if getattr(st, name) is not None:
                setattr(st, name, fn(getattr(st, name)))
        st.trace = None
        return self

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
    def _advance(self, u_enc: torch.Tensor, target: torch.Tensor | None = None) -> torch.Tensor:
        """One step of eqs. (2)-(4) without validation (the hot path).

        u_enc (B, R) or (K, B, R), already encoded; target (B, O) or (K, B, O) or None.
        Returns x_O(k+1) (K, B, O) and records a :class:`StepTrace`.
        """
        st = self._st
        x_out = st.x_out
        if u_enc.ndim == 2:
            u_enc = u_enc.expand(x_out.shape[0], x_out.shape[1], u_enc.shape[1])
        z = torch.cat((u_enc, x_out, st.y_res), dim=-1)  # z(k) = [u(k), y(k)]
        x = torch.bmm(z, self.weight.transpose(1, 2))  # eq. (2): x(k+1) = [W_in | W_net] z(k)
        O = x_out.shape[2]
        out, x_res = (
            x[..., :O],
            x[..., O:],
        )  # x_O(k+1) = q_hat (linear outputs), reservoir net input
        y_res = torch.addcmul(self.bias.unsqueeze(1), self.gain.unsqueeze(1), x_res).sigmoid_()
        err = None if target is None else out - target
        st.index += 1
        st.trace = StepTrace(z, out, x_res, y_res, err, st.err, st.index)
        st.x_out, st.x_res, st.y_res, st.err = out, x_res, y_res, err
        return out

    def _as_signal(self, v, name: str, width: int, max_ndim: int) -> torch.Tensor:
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
        v = v.to(dtype=self.dtype, device=self.device)
        if not torch.isfinite(v).all():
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
            out = out.select(-2, 0)
            return out if self.stacked else out.select(-2, 0)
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
        u = self._as_signal(u, "u", self.n_inputs, 3)
        batch = self._batch_of(u, "u", u.ndim)
        if target is not None:
            target = self._as_signal(target, "target", self.n_outputs, 3)
            if target.ndim >= 2 and target.shape[-2] != batch:
                raise ValueError(f"target batch {target.shape[-2]} != input batch {batch}")
            self._batch_of(target, "target", target.ndim)
            if target.ndim == 1:
                target = target.unsqueeze(0)
        self._ensure_state(batch)
        u_enc = self.encode(u if u.ndim > 1 else u.unsqueeze(0))
        out = self._advance(u_enc, target)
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
        u_enc = self.encode(u_seq)
        out = torch.stack([self._advance(u_t) for u_t in u_enc])  # (T, K, B, O)
        return self._shape_out(out, unbatched)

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

        Builds ``u = [o_left, o_right, e_left, e_right]`` with :func:`torchrc.models.as_inputs`,
        then :func:`torchrc.models.run_recurrent`: reset to the fixed random state of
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
            out = run_recurrent(
                lambda b: self.reset_state(b, generator=gens),
                lambda u_t: self._advance(u_t),
                u_enc,
                self.settle_steps,
            )  # (T, K, 1, O)
        finally:
            self._restore_state(saved)
        out = out[:, :, 0]
        return out.transpose(0, 1).contiguous() if self.stacked else out[:, 0].contiguous()
