"""The recurrent reservoir network of the paper (section III, eqs. 2-5, Table I) as an nn.Module.

The first ``O`` neurons are the linear outputs (``x(k) = (q_hat(k), x_{O+1}(k), ..., x_N(k))``,
eq. 5; ``q_hat`` feeds back into the reservoir), the others Fermi neurons with gain ``a`` and bias
``b`` (eq. 4, adapted by ``torchrc.optim.IntrinsicPlasticity``). Connections *into* the
outputs are adapted by ``torchrc.optim.BPDC``; all others are random and fixed. Equations:
``torchrc.reservoir.step``; connectivity (Table I): ``torchrc.reservoir.connectivity``;
compiled fast path: ``torchrc.reservoir.fast``.

Weight layout: one parameter ``weight = [W_in | W_net]`` ``(K, N, P)`` acts on the presynaptic
vector ``z(k) = [u_enc(k), y(k)]`` (``P = R + N``: inputs, the ``O`` outputs, the ``M = N - O``
reservoir neurons), so eq. (2) is ``x(k+1) = weight @ z(k)``. Views: ``w_out = weight[:, :O]``
(into the outputs, what BPDC adapts), ``w_res = weight[:, O:]`` (fixed), ``W_in``, ``W_net``. The
bool buffer ``mask`` marks present connections; absent ones are exactly zero. The input encoding
``u_enc = (u - input_centre) / input_scale`` (``Reservoir.set_input_encoding``, identity by
default) is applied to every input.

Several networks at once: ``Reservoir(seeds=[0, 1, 2])`` holds ``K = 3`` independent networks
(leading dimension ``K`` everywhere, state ``(K, B, N)``, one batched computation). Network ``k``
is bitwise the network ``Reservoir(seed=seeds[k])`` would build and (up to float rounding of the
batched products) trains and predicts like it; ``Reservoir.select`` extracts it. A stacked
module returns signals with the ``K`` dimension, a single one (``seed=``) without it.

Engine surface (what ``torchrc.reservoir.online``, ``torchrc.reservoir.fused``,
``torchrc.reservoir.runs`` and ``torchrc.optim`` use): ``Reservoir.advance`` (the
unvalidated hot-path step), ``Reservoir.run`` (a sequence of them), ``Reservoir.last_step``
(the ``StepTrace`` BPDC and IP read), ``Reservoir.state``, ``Reservoir.save_state`` /
``Reservoir.restore_state``, ``Reservoir.fused_plan`` and ``Reservoir.outputs_updated``.
The validated user-facing runs (``step``, ``forward``, ``predict_sequence``, ``predict``) come
from ``torchrc.reservoir.runs.ReservoirRuns``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from torchrc.compat.torch import StatefulModule
from torchrc.devices import check_device
from torchrc.reservoir import fast
from torchrc.reservoir import step as eqs
from torchrc.reservoir.config import PAPER, ReservoirConfig, scale_spectral_radius
from torchrc.reservoir.connectivity import (
    CONNECTIONS,
    TABLE_I_INIT_RANGE,
    TABLE_I_SPARSENESS,
    SeedLike,
    as_generator,
    draw_network,
    merge_table,
)
from torchrc.reservoir.esn_fast import GeneralPlanCache, native_run
from torchrc.reservoir.runs import ReservoirRuns
from torchrc.reservoir.state import ReservoirState, StepTrace
from torchrc.reservoir.views import ReservoirViews

if TYPE_CHECKING:
    from torchrc.reservoir.esn_fast import GeneralPlan
    from torchrc.reservoir.learn_lane import LearnLane
    from torchrc.reservoir.native import Plan
    from torchrc.types import Device, TensorLike

__all__ = ["CONNECTIONS", "PAPER", "TABLE_I_INIT_RANGE", "TABLE_I_SPARSENESS", "Reservoir",
           "ReservoirConfig", "ReservoirState", "StepTrace"]  # fmt: skip


class Reservoir(ReservoirViews, ReservoirRuns, StatefulModule):
    """Reservoir network with linear output neurons: an echo-state network, or the paper's network.

    By default an echo-state network (tanh units, spectral radius 0.9, readout of the new state
    with a bias, zero initial state; knobs in ``torchrc.reservoir.config``). The paper's
    network (eqs. 2-5, Table I) is ``Reservoir.paper(...)`` = ``Reservoir(..., **PAPER)``.

    Parameters
    ----------
    n_inputs : int
        ``R``, input width (12: ``u = [o_left, o_right, e_left, e_right]``).
    n_outputs : int
        ``O``, number of (linear) output neurons = joint angles (15).
    n_reservoir : int
        ``M``, number of Fermi reservoir neurons (500); ``N = O + M``.
    spectral_radius, leak_rate, input_scaling, bias, activation, connectivity,
    input_connectivity, feedback, feedback_scaling, readout_bias, readout, state_init,
    readout_inputs
        The reservoir-computing knobs (``ReservoirConfig``).
        ``spectral_radius`` rescales the recurrent block at construction (its effective value:
        ``effective_spectral_radius``); ``bias`` draws the initial neuron biases uniform in
        ``[-bias, bias]``.
    sparseness, init_range : mapping, optional
        Per-block overrides of the tables the knobs produce (fraction present, in [0, 1];
        half-width of the uniform init); keys in ``CONNECTIONS``.
    seed : int or torch.Generator
        Seed of a single network. Weights are drawn from this generator; it then keeps drawing the
        random states of ``reset_state``. Same seed -> identical network.
    seeds : sequence of int or torch.Generator, optional
        Build a *stacked* module of ``K = len(seeds)`` independent networks instead; overrides
        ``seed``.
    state_range : float
        ``reset_state`` draws every activation ``x_i`` i.i.d. uniform in
        ``[-state_range, state_range]`` (default 0.1).
    settle_steps : int
        Steps on the first sample before ``predict_sequence`` records outputs (default 30).
    predict_seed : int
        Seed of the (fixed) random start state of ``predict_sequence`` (deterministic).
    dtype, device
        Of parameters and buffers (default: torch's default dtype, CPU). ``.to()`` works as usual.
    native : bool
        Use the compiled kernel (``torchrc.reservoir.fast``) for steps on CPU in
        float32/float64 (default True; falls back to PyTorch ops when it is unavailable). Same
        results to float rounding.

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
        spectral_radius: float | None = 0.9,
        leak_rate: float = 1.0,
        input_scaling: float | None = 1.0,
        bias: float = 0.0,
        activation: str = "tanh",
        connectivity: float | None = 0.1,
        input_connectivity: float | None = 1.0,
        feedback: bool = False,
        feedback_scaling: float = 1.0,
        readout_bias: bool = True,
        readout: str = "after",
        state_init: str = "zeros",
        readout_inputs: bool = False,
        sparseness: Mapping[str, float] | None = None,
        init_range: Mapping[str, float] | None = None,
        seed: SeedLike = 0,
        seeds: Sequence[SeedLike] | None = None,
        state_range: float = 0.1,
        settle_steps: int = 30,
        predict_seed: int = 0,
        dtype: torch.dtype | None = None,
        device: Device | None = None,
        native: bool = True,
    ) -> None:
        super().__init__()
        for name, val in (("n_inputs", n_inputs), ("n_outputs", n_outputs),
                          ("n_reservoir", n_reservoir)):  # fmt: skip
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
                raise ValueError(f"{name} must be a positive int, got {val!r}")
        if not (np.isfinite(state_range) and state_range >= 0):
            raise ValueError(f"state_range must be finite and >= 0, got {state_range}")
        if settle_steps < 0:
            raise ValueError(f"settle_steps must be >= 0, got {settle_steps}")
        self.n_inputs, self.n_outputs, self.n_reservoir = (
            int(n_inputs), int(n_outputs), int(n_reservoir))  # fmt: skip
        self.config = ReservoirConfig(
            spectral_radius=spectral_radius, leak_rate=leak_rate, input_scaling=input_scaling,
            bias=bias, activation=activation, connectivity=connectivity,
            input_connectivity=input_connectivity, feedback=bool(feedback),
            feedback_scaling=feedback_scaling, readout_bias=bool(readout_bias), readout=readout,
            state_init=state_init, readout_inputs=bool(readout_inputs))  # fmt: skip
        sp_table, ir_table = self.config.tables()
        self.sparseness = merge_table("sparseness", sparseness, sp_table, 0.0, 1.0)
        self.init_range = merge_table("init_range", init_range, ir_table, 0.0,
                                      float("inf"))  # fmt: skip
        self.stacked = seeds is not None
        seed_list = list(seeds) if self.stacked else [seed]
        if not seed_list:
            raise ValueError("seeds must name at least one network")
        self.seeds = [s if isinstance(s, torch.Generator) else int(s) for s in seed_list]
        self.state_range = float(state_range)
        self.settle_steps = int(settle_steps)
        self.predict_seed = int(predict_seed)
        self.native = bool(native)
        self._fast = fast.PlanCache()
        self._general = GeneralPlanCache()

        dtype = dtype or torch.get_default_dtype()
        self._generators = [as_generator(s) for s in self.seeds]
        w_out, w_res, m_out, m_res = zip(*(
            draw_network(g, self.n_inputs, self.n_outputs, self.n_reservoir, self.sparseness,
                         self.init_range) for g in self._generators))  # fmt: skip
        check_device(device)
        kw = {"dtype": dtype, "device": device}
        K, M, R, O = len(self.seeds), self.n_reservoir, self.n_inputs, self.n_outputs
        w_res = list(w_res)
        sr = self.config.spectral_radius
        if sr is not None:  # the recurrent block, per network
            rr = slice(R + O, R + O + M)
            for k, w in enumerate(w_res):
                w = w.clone()
                w[:, rr] = scale_spectral_radius(w[:, rr], sr)
                w_res[k] = w
        weight = torch.cat((torch.stack(w_out), torch.stack(w_res)), dim=1)
        self.weight = nn.Parameter(weight.to(**kw), requires_grad=False)
        self.gain = nn.Parameter(torch.ones(K, M, **kw), requires_grad=False)
        b0 = torch.zeros(K, M, dtype=torch.float64)
        if self.config.bias > 0:
            for k, g in enumerate(self._generators):
                b0[k] = (torch.rand(M, generator=g, dtype=torch.float64) * 2 - 1) * self.config.bias
        self.bias = nn.Parameter(b0.to(**kw), requires_grad=False)
        if self.config.readout_bias:
            self.out_bias = nn.Parameter(torch.zeros(K, O, **kw), requires_grad=False)
        else:
            self.register_parameter("out_bias", None)
        self.register_buffer(
            "mask", torch.cat((torch.stack(m_out), torch.stack(m_res)), dim=1).to(device=device)
        )
        self.register_buffer("input_centre", torch.zeros(R, **kw))
        self.register_buffer("input_scale", torch.ones(R, **kw))
        self._st = ReservoirState()  # a plain object: hot-path updates bypass nn.Module

    def select(self, k: int) -> Reservoir:
        """Network ``k`` of a stacked module as a single (unstacked) ``Reservoir`` (a copy).

        Weights, gain/bias, masks, input encoding and the state of network k's reset generator
        are copied (the copy's ``seed`` is ``seeds[k]``, 0 if that was a Generator). Its dynamic
        state is empty.

        Parameters
        ----------
        k : int
            Index of the network, ``-K <= k < K``.

        Returns
        -------
        Reservoir
            The copy, ``n_networks == 1``.

        Raises
        ------
        ValueError
            ``k`` out of range.
        """
        if not (-self.n_networks <= k < self.n_networks):
            raise ValueError(f"network index {k} out of range for {self.n_networks} networks")
        k = k % self.n_networks
        seed = self.seeds[k]
        net = Reservoir(
            self.n_inputs, self.n_outputs, self.n_reservoir, **self.config.as_dict(),
            sparseness=self.sparseness,
            init_range=self.init_range, seed=seed if isinstance(seed, int) else 0,
            state_range=self.state_range, settle_steps=self.settle_steps,
            predict_seed=self.predict_seed, dtype=self.dtype, device=self.device,
            native=self.native,
        )  # fmt: skip
        sd = {
            n: (t[k : k + 1] if t.ndim and n not in ("input_centre", "input_scale") else t)
            for n, t in self.state_dict().items()
        }
        net.load_state_dict(sd)
        return net

    @classmethod
    def paper(cls, n_inputs: int = 12, n_outputs: int = 15, n_reservoir: int = 500,
              **kwargs: Any) -> Reservoir:
        """The paper's network (Table I, eqs. 2-5): ``Reservoir(..., **PAPER, **kwargs)``.

        Logistic units without leak, the raw Table I weight ranges, outputs as neurons of the
        network (they read the old state and feed back), random resets; what every IK preset
        builds.

        Parameters
        ----------
        n_inputs : int
            ``R``.
        n_outputs : int
            ``O``.
        n_reservoir : int
            ``M``.
        **kwargs
            Further ``Reservoir`` arguments (``seed``, ``seeds``, ``sparseness``,
            ``init_range``, ...); they override ``PAPER``.

        Returns
        -------
        Reservoir
            The network.
        """
        return cls(n_inputs, n_outputs, n_reservoir, **{**PAPER, **kwargs})

    def effective_spectral_radius(self) -> torch.Tensor:
        """``rho((1 - a) I + a diag(g) W_rr)`` per network, ``(K,)`` float64 (single: 0-d).

        The radius of the linearised state update around 0 for tanh/identity units (leak ``a``,
        gains ``g``, recurrent block ``W_rr``); for logistic units the slope at the operating
        point is ``g y (1 - y)``, so this is an upper bound there (times 4).
        """
        from torchrc.metrics import effective_spectral_radius

        R, O = self.n_inputs, self.n_outputs
        w = self.weight.detach()[:, O:, R + O:]
        out = torch.stack([effective_spectral_radius(w[k], self.config.leak_rate,
                                                     self.gain.detach()[k])
                           for k in range(self.n_networks)])  # fmt: skip
        return out if self.stacked else out[0]

    def extra_repr(self) -> str:
        s = f"R={self.n_inputs}, O={self.n_outputs}, M={self.n_reservoir}"
        return s + (f", seeds={self.seeds}" if self.stacked else f", seed={self.seeds[0]}")

    # ------------------------------------------------------------------ input encoding
    def set_input_encoding(self, centre: TensorLike | None = None,
                           scale: TensorLike | None = None) -> None:
        """Set the fixed affine encoding ``u_enc = (u - centre) / scale``.

        Parameters
        ----------
        centre : TensorLike or None
            ``(R,)`` or a scalar; None leaves it unchanged.
        scale : TensorLike or None
            ``(R,)`` or a scalar, finite and > 0; None leaves it unchanged.

        Raises
        ------
        ValueError
            NaN/inf in either, or a scale that is not positive.
        """
        for name, val, buf in (("centre", centre, self.input_centre),
                               ("scale", scale, self.input_scale)):  # fmt: skip
            if val is None:
                continue
            t = torch.as_tensor(val, dtype=buf.dtype, device=buf.device).expand_as(buf)
            if not torch.isfinite(t).all():
                raise ValueError(f"input encoding {name} contains NaN or inf")
            if name == "scale" and not (t > 0).all():
                raise ValueError(f"input encoding scale must be > 0, got {t.tolist()}")
            buf.copy_(t)

    def encode(self, u: torch.Tensor) -> torch.Tensor:
        """Encode raw inputs: ``(u - input_centre) / input_scale``.

        Parameters
        ----------
        u : torch.Tensor
            ``(..., R)`` raw inputs.

        Returns
        -------
        torch.Tensor
            ``(..., R)`` encoded inputs.
        """
        return (u - self.input_centre) / self.input_scale

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> ReservoirState:
        """The dynamic state (``ReservoirState``; not saved in the state_dict)."""
        return self._st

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
        """The ``StepTrace`` of the most recent step (what BPDC and IP read)."""
        return self._st.trace

    @property
    def batch_size(self) -> int | None:
        """``B`` of the current state (None before the first reset)."""
        x_out = self._st.x_out
        return None if x_out is None else x_out.shape[1]

    def reset_state(self, batch: int = 1,
                    generator: torch.Generator | Sequence[torch.Generator] | None = None,
                    x0: torch.Tensor | None = None, *,
                    mode: str | None = None) -> torch.Tensor:
        """Re-initialise the state: zeros, random (as the paper does every epoch) or ``x0``.

        ``mode`` "zeros" or "random" (default: the config's ``state_init``; "random" for the
        paper's network). Random: every activation ``x_i(0)`` (outputs and reservoir) is drawn
        i.i.d. uniform in ``[-state_range, state_range]``. In the paper's form ``y = f(x)``; in
        the general form the drawn values are the activities ``y`` themselves. Network ``k`` draws its ``(B, N)`` block from
        its own generator (``generator[k]``), so a stacked network starts exactly like the same seed
        alone. The recorded error is cleared (the first step has no ``e(k)``).

        Parameters
        ----------
        batch : int
            ``B``, independent copies of the state per network (they share the weights).
        generator : torch.Generator or sequence of K generators, optional
            Default: the module's own per-network generators (seeded by ``seed``/``seeds``).
        x0 : (K, B, N) tensor, optional
            Use these activations instead of drawing (e.g. the draw of an earlier reset with a
            fixed seed, which is what ``predict_sequence`` replays); ``generator`` is ignored.

        mode : str or None
            "zeros" or "random"; None: the config's ``state_init``.

        Returns
        -------
        torch.Tensor
            ``(K, B, N)`` initial activations (also ``x``).

        Raises
        ------
        ValueError
            A bad ``batch``, ``mode``, ``generator`` or ``x0``.
        """
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ValueError(f"batch must be a positive int, got {batch!r}")
        mode = self.config.state_init if mode is None else mode
        if mode not in ("zeros", "random"):
            raise ValueError(f"reset_state mode must be 'zeros' or 'random', got {mode!r}")
        K, N, O = self.n_networks, self.n_neurons, self.n_outputs
        if generator is None:
            gens = self._generators
        elif isinstance(generator, torch.Generator):
            gens = [generator] * K
        else:
            gens = list(generator)
            if len(gens) != K:
                raise ValueError(f"need one generator per network ({K}), got {len(gens)}")
        if x0 is not None:
            if tuple(x0.shape) != (K, batch, N):
                raise ValueError(f"x0 must have shape ({K}, {batch}, {N}), got {tuple(x0.shape)}")
            if not torch.isfinite(x0).all():
                raise ValueError("x0 contains NaN or inf")
            x = x0.to(dtype=self.dtype, device=self.device, copy=True)   # the state is written
        elif mode == "zeros":
            x = torch.zeros(K, batch, N, dtype=self.dtype, device=self.device)
        else:
            r = self.state_range
            x = torch.stack(
                [(torch.rand(batch, N, generator=g, dtype=torch.float64) * 2 - 1) * r
                 for g in gens]
            ).to(dtype=self.dtype, device=self.device)
        st = self._st
        st.x_out = x[..., :O].contiguous()
        st.x_res = x[..., O:].contiguous()
        if self.config.paper_form:
            st.y_res = eqs.fermi(st.x_res, self.gain.unsqueeze(1), self.bias.unsqueeze(1))
        else:  # the state is the activity itself (leaky integration)
            st.y_res = st.x_res.clone()
        st.err = None
        st.trace = None
        return x

    def save_state(self) -> ReservoirState:
        """Detach the current dynamic state and return it.

        The module starts with an empty one (same step counter); ``restore_state`` puts it back.

        Returns
        -------
        ReservoirState
            The detached state.
        """
        saved, self._st = self._st, ReservoirState()
        self._st.index = saved.index
        return saved

    def restore_state(self, saved: ReservoirState) -> None:
        """Reinstall a state from ``save_state`` (the step counter stays monotonic).

        Parameters
        ----------
        saved : ReservoirState
            What ``save_state`` returned.
        """
        saved.index = max(saved.index, self._st.index)
        self._st = saved

    def _after_apply(self, fn) -> None:  # keeps the state on the module's device/dtype
        self._fast = fast.PlanCache()
        self._general = GeneralPlanCache()
        st = self._st
        for name in ("x_out", "x_res", "y_res", "err"):
            if getattr(st, name) is not None:
                setattr(st, name, fn(getattr(st, name)))
        st.trace = None

    def get_extra_state(self) -> torch.Tensor:
        """The states of the per-network reset generators, ``(K, S)`` uint8 (in the state_dict,
        so a resumed training draws the same random resets as an uninterrupted one)."""
        return torch.stack([g.get_state() for g in self._generators])

    def set_extra_state(self, state) -> None:
        K = self.n_networks
        if not (isinstance(state, torch.Tensor) and state.dtype == torch.uint8
                and state.ndim == 2 and state.shape[0] == K):  # fmt: skip
            raise ValueError(
                f"Reservoir extra state must be the (K={K}, S) uint8 generator states, got "
                f"{type(state).__name__} {getattr(state, 'shape', '')}"
            )
        for g, s in zip(self._generators, state.cpu()):
            g.set_state(s.clone())

    def _after_load_state_dict(self, prefix, missing_keys) -> None:
        key = prefix + "_extra_state"  # torch's key of get_extra_state()
        if key in missing_keys:  # a state_dict from before the generators were saved
            missing_keys.remove(key)
        self._fast = fast.PlanCache()  # new weights: rebuild the sparse layout
        self._general = GeneralPlanCache()

    def __setattr__(self, name, value):
        super().__setattr__(name, value)
        if name in fast.PLAN_TENSORS:
            self._fast = fast.PlanCache()
            self._general = GeneralPlanCache()

    # ------------------------------------------------------------------ engine
    def fused_plan(self) -> Plan | None:
        """The compiled kernel's plan for the current tensors (see ``fast.PlanCache``).

        Returns
        -------
        Plan or None
            A ``torchrc.reservoir.native.Plan``, or None: use PyTorch ops.
        """
        return self._fast.get(self)

    @property
    def plan_cache(self) -> fast.PlanCache:
        """The cache of the compiled kernel's plan (``fast.PlanCache``; a new one whenever a
        plan tensor is replaced)."""
        return self._fast

    def learn_lane(self, learn: tuple) -> LearnLane:
        """The one-call route of ``step(u, target=d, learn=learn)`` (cached with the plan).

        Parameters
        ----------
        learn : tuple
            The optimizers to step after the network step.

        Returns
        -------
        LearnLane
            A ``torchrc.reservoir.learn_lane.LearnLane``.
        """
        cache = self._fast
        lane = cache.lane
        if lane is not None and lane.learn is learn:  # the same tuple as last call: its lane
            return lane
        return cache.lane_for(self, learn)

    def outputs_updated(self, version_before: int) -> None:
        """Note from a rule (BPDC) that wrote only rows ``:O`` of ``weight`` in place.

        The compiled kernel's layout of the fixed rows stays valid.

        Parameters
        ----------
        version_before : int
            ``weight``'s version counter before the rule's write.
        """
        self._fast.outputs_updated(self.weight, version_before)
        self._general.outputs_updated(self, version_before)

    def advance(self, u_enc: torch.Tensor, target: torch.Tensor | None = None, *,
                encode: bool = False, check: bool = False) -> torch.Tensor:  # fmt: skip
        """One step of eqs. (2)-(4) without validation (the hot path of the online schedule).

        A state must exist (``reset_state``). Records ``last_step``. Runs in the compiled kernel
        when ``fused_plan`` has one, else in PyTorch ops (``torchrc.reservoir.step.step``).

        Parameters
        ----------
        u_enc : torch.Tensor
            ``(B, R)`` or ``(K, B, R)``, already encoded (raw with ``encode=True``).
        target : torch.Tensor or None
            ``(B, O)`` or ``(K, B, O)`` desired outputs (the error is recorded), or None.
        encode : bool
            Encode ``u_enc`` first.
        check : bool
            Raise ValueError (and leave the state alone) if the input has NaN/inf.

        Returns
        -------
        torch.Tensor
            ``(K, B, O)``, the outputs ``x_O(k+1)``.
        """
        st = self._st
        x_out = st.x_out
        if not self.config.paper_form:
            return self._general_step(u_enc, target, encode, check)
        plan = None if u_enc.requires_grad or u_enc.dtype != x_out.dtype else self._fast.get(self)
        if plan is not None:
            return fast.kernel_step(st, plan, u_enc, target, encode, check)
        if check and not torch.isfinite(u_enc).all():
            raise ValueError("u contains NaN or inf")
        if encode:
            u_enc = self.encode(u_enc)
        z, out, x_res, y_res = eqs.step(u_enc, x_out, st.y_res, self.weight, self.gain, self.bias)
        err = None if target is None else out - target
        st.index += 1
        st.trace = StepTrace(z, out, x_res, y_res, err, st.err, st.index)
        st.set_torch(out, x_res, y_res, err)
        return out

    def general_plan(self) -> GeneralPlan | None:
        """The native route's plan in the general (echo-state) form.

        Returns
        -------
        GeneralPlan or None
            A ``torchrc.reservoir.esn_fast.GeneralPlan``, or None (no state, another dtype, or
            no native route).
        """
        if self._st.x_out is None or self._st.x_out.dtype != self.weight.dtype:
            return None
        return self._general.get(self)

    def native_run(self, u: torch.Tensor, target: torch.Tensor | None = None,
                   closed_from: int | None = None, record_states: bool = False,
                   record_outputs: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``T`` raw inputs in one native call (``esn_fast.native_run``); needs ``general_plan``.

        Parameters
        ----------
        u : torch.Tensor
            ``(T, B or 1, R)`` raw inputs.
        target : torch.Tensor or None
            ``(K, B, O)``, the last step's desired output (its error is recorded), or None.
        closed_from : int or None
            First step that feeds the outputs back as inputs (closed loop), or None.
        record_states : bool
            Also return the reservoir states.
        record_outputs : bool
            Return every step's outputs (False: the last step's only).

        Returns
        -------
        outs : torch.Tensor
            ``(T, K, B, O)``, or ``(1, K, B, O)`` without ``record_outputs``.
        states : torch.Tensor or None
            ``(T, K, B, M)`` with ``record_states``, else None.
        """
        return native_run(self._st, self._general.get(self), u, target, closed_from,
                          record_states, record_outputs=record_outputs)

    def _general_step(self, u_enc, target, encode: bool, check: bool) -> torch.Tensor:
        """``advance`` in the general (echo-state) form: native kernel or PyTorch ops."""
        st = self._st
        if check and not torch.isfinite(u_enc).all():
            raise ValueError("u contains NaN or inf")
        plan = None
        if u_enc.ndim == 2 and not u_enc.requires_grad and u_enc.dtype == st.x_out.dtype:
            plan = self._general.get(self)
        if plan is not None:
            outs, _ = native_run(st, plan, u_enc.unsqueeze(0), target, encoded=not encode)
            return outs[0]
        if encode:
            u_enc = self.encode(u_enc)
        cfg = self.config
        z, out, x_res, y_res = eqs.esn_step(
            u_enc, st.x_out, st.y_res, self.weight, self.gain, self.bias, self.out_bias,
            cfg.leak_rate, cfg.activation, cfg.readout == "after")  # fmt: skip
        err = None if target is None else out - target
        st.index += 1
        st.trace = StepTrace(z, out, x_res, y_res, err, st.err, st.index)
        st.set_torch(out, x_res, y_res, err)
        return out

    def run_encoded(self, u_enc: torch.Tensor) -> torch.Tensor:
        """Steps over encoded inputs, unvalidated.

        A shared batch-1 sequence runs in one kernel call (``torchrc.reservoir.fast.run_sequence``);
        otherwise one ``advance`` per sample. Both leave the same state and last-step trace.

        Parameters
        ----------
        u_enc : torch.Tensor
            ``(T, B, R)`` or ``(T, K, B, R)`` encoded inputs.

        Returns
        -------
        torch.Tensor
            ``(T, K, B, O)`` outputs.
        """
        plan = None
        if u_enc.ndim == 3 and u_enc.shape[1] == 1 and not u_enc.requires_grad:
            plan = self._fast.get(self) if u_enc.dtype == self._st.x_out.dtype else None
        if plan is not None and self.config.paper_form:
            return fast.run_sequence(self._st, plan, u_enc[:, 0].contiguous())
        if u_enc.ndim == 3 and not self.config.paper_form and not u_enc.requires_grad:
            gplan = self.general_plan() if u_enc.dtype == self._st.x_out.dtype else None
            if gplan is not None:  # the general form: one native call
                return native_run(self._st, gplan, u_enc, encoded=True)[0]
        return torch.stack([self.advance(u_t) for u_t in u_enc])
