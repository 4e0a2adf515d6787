"""The validated public runs of a reservoir: ``step``, ``forward``, ``predict_sequence``, ``predict``.

``ReservoirRuns`` is a mixin of ``torchrc.reservoir.Reservoir`` written only against its
public engine surface (``advance``, ``run``, ``reset_state``, ``save_state``/``restore_state``,
``batch_size``, ``encode``): it checks and reshapes the user's signals
(``torchrc.reservoir.signals``) and runs the fixed-start protocol of the IK models.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from torchrc.compat.torch import tensor_version
from torchrc.data.inputs import as_inputs
from torchrc.reservoir import fast, signals

if TYPE_CHECKING:
    from collections.abc import Sequence

    from torch.optim import Optimizer

    from torchrc.readouts.base import Readout
    from torchrc.types import TensorLike

__all__ = ["ReservoirRuns"]


class ReservoirRuns:
    """Public, validated runs of a ``Reservoir`` (see module docstring)."""

    def _signal(self, v, name: str, width: int, max_ndim: int, finite: bool = True):
        return signals.as_signal(v, name, width, max_ndim, self.weight, finite)

    def _ensure_state(self, batch: int) -> None:
        current = self.batch_size
        if current is None:
            self.reset_state(batch)
        elif current != batch:
            raise ValueError(
                f"input batch {batch} does not match the state batch {current}; "
                f"call reset_state(batch={batch})"
            )

    def step(self, u: TensorLike, target: TensorLike | None = None, *,
             learn: Sequence[Optimizer] = ()) -> torch.Tensor:
        """One time step ``k -> k+1`` of eqs. (2)-(4); optionally records the output error.

        Parameters
        ----------
        u : TensorLike
            ``(R,)``, ``(B, R)`` or, stacked, ``(K, B, R)``: raw input ``u(k)`` (encoded
            internally); ``(R,)`` and ``(B, R)`` go to all networks.
        target : TensorLike or None
            Shaped like the output: desired output ``d(k+1)``. When given, the module records ``e(k+1) = q_hat(k+1) - d``
            in ``last_step``, which ``torchrc.optim.BPDC`` reads. This is how the target
            reaches the optimizer.
        learn : Sequence[Optimizer]
            Optimizers of this network to step after the network step, in order:
            ``net.step(u, target=d, learn=(bpdc, ip))`` is ``out = net.step(u, target=d);
            bpdc.step(); ip.step()`` -- the same updates, step counts and errors. For one
            unbatched sample on the native route with a plain ``BPDC`` and/or
            ``IntrinsicPlasticity`` (no step hooks) the step and both updates run in one kernel
            call; otherwise the optimizers' ``step()`` is called. The losses of the steps are
            not returned (``last_step.err`` holds the error).

        Returns
        -------
        torch.Tensor
            ``(O,)``, ``(B, O)`` or, stacked, ``(K, O)`` / ``(K, B, O)``: output activations
            ``x_1..O(k+1)``. Starts from a random state (``reset_state``)
            if none exists.

        Raises
        ------
        TypeError
            ``learn`` is not a sequence of optimizers.
        """
        if learn:
            if type(learn) is not tuple:
                if isinstance(learn, (str, bytes)) or not hasattr(learn, "__iter__"):
                    raise TypeError("learn must be a sequence of optimizers of this network, "
                                    f"got {type(learn).__name__}")
                learn = tuple(learn)
            out = self.learn_lane(learn).step(u, target)
            if out is None:  # the per-call route
                bad = [type(o).__name__ for o in learn if not callable(getattr(o, "step", None))]
                if bad:
                    raise TypeError("learn must hold optimizers (with a step() method), got "
                                    + ", ".join(bad))
                out = self.step(u, target)
                for opt in learn:
                    opt.step()
            return out
        out = self._step_lane(u, target)
        if out is not None:
            return out
        u = self._signal(u, "u", self.n_inputs, 3, finite=False)  # advance checks
        K, stacked = self.n_networks, self.stacked
        batch = signals.batch_of(u, "u", u.ndim, stacked, K)
        if target is not None:
            target = self._signal(target, "target", self.n_outputs, 3)
            if target.ndim >= 2 and target.shape[-2] != batch:
                raise ValueError(f"target batch {target.shape[-2]} != input batch {batch}")
            signals.batch_of(target, "target", target.ndim, stacked, K)
            if target.ndim == 1:
                target = target.unsqueeze(0)
        self._ensure_state(batch)
        out = self.advance(u if u.ndim > 1 else u.unsqueeze(0), target, encode=True, check=True)
        return signals.public_shape(out, u.ndim == 1, stacked)

    def _step_lane(self, u, target):
        """``step`` of one unbatched sample straight in the kernel (same result), or None
        when it does not apply: u (R,) and target (O,) or None, CPU tensors of the module's
        dtype without grad, an existing batch-1 state, the paper form with a kernel plan."""
        if type(u) is not torch.Tensor or u.ndim != 1 or u.requires_grad or not u.is_cpu:
            return None
        if target is not None and (type(target) is not torch.Tensor or target.ndim != 1
                                   or target.requires_grad or not target.is_cpu):  # fmt: skip
            return None
        plan = self.fused_plan()
        if plan is None or u.dtype is not plan.dtype or u.shape[0] != plan.R:
            return None
        if target is not None and (target.dtype is not plan.dtype or target.shape[0] != plan.O):
            return None
        st = self.state
        r = st.result
        if r is not None:
            if r.out_np.shape[1] != 1:
                return None
        elif st.x_out is None or st.x_out.shape[1] != 1:
            return None
        return fast.public_step(st, plan, u, target, self.stacked)

    def record_target(self, target: TensorLike) -> None:
        """Give the last step its desired output after the fact: ``e(k+1) = q_hat(k+1) - d``.

        For feedback-error learning the teacher ``d(k+1)`` is known only after the network has
        answered (e.g. the refined posture of ``torchrc.HybridIK``): ``step(u)``, compute
        ``d``, ``record_target(d)``, then ``BPDC.step()`` — the same update as
        ``step(u, target=d)``.

        Parameters
        ----------
        target : TensorLike
            The desired output ``d(k+1)``, shaped like the last step's output.

        Raises
        ------
        RuntimeError
            No step yet.
        ValueError
            The last step already has a target, or a bad shape.
        """
        trace = self.last_step
        if trace is None:
            raise RuntimeError("record_target needs a step first (call step(u))")
        if trace.err is not None:
            raise ValueError("the last step already has a target")
        d = self._signal(target, "target", self.n_outputs, 3)
        out = trace.out                                   # (K, B, O)
        if d.ndim == 1:
            d = d.expand_as(out)
        elif d.ndim == 2:
            d = d.unsqueeze(0).expand_as(out) if d.shape[0] == out.shape[1] else d
        if d.shape != out.shape:
            raise ValueError(f"target shape {tuple(target.shape)} does not match the last "
                             f"output {tuple(out.shape)}")
        err = out - d
        trace.err = err
        self.state.err = err

    def forward(self, u_seq: TensorLike) -> torch.Tensor:
        """Run a whole input sequence from the current state (eqs. 2-4, one step per sample).

        Parameters
        ----------
        u_seq : TensorLike
            ``(T, R)``, ``(T, B, R)`` or, stacked, ``(T, K, B, R)`` raw inputs; ``(T, R)``/``(T, B, R)`` are shared by all networks of a stacked module.

        Returns
        -------
        torch.Tensor
            ``(T, O)``, ``(T, B, O)`` or, stacked, ``(T, K, O)`` / ``(T, K, B, O)``: output
            activations after each step. The state continues from where it was (a random
            reset if there is none); call ``reset_state`` to start afresh.
        """
        u_seq = self._signal(u_seq, "u_seq", self.n_inputs, 4)
        if u_seq.ndim < 2:
            raise ValueError(
                f"u_seq must have a time dimension (T, ..., {self.n_inputs}), "
                f"got {tuple(u_seq.shape)}"
            )
        unbatched = u_seq.ndim == 2
        if unbatched:
            u_seq = u_seq.unsqueeze(1)
        batch = signals.batch_of(u_seq, "u_seq", u_seq.ndim - 1, self.stacked, self.n_networks)
        self._ensure_state(batch)
        out = self.run_encoded(self.encode(u_seq))  # (T, K, B, O)
        return signals.public_shape(out, unbatched, self.stacked)

    # ------------------------------------------------------------------ reservoir computing
    @torch.no_grad()
    def run(self, u: TensorLike, *, reset: bool = False) -> torch.Tensor:
        """Collect the reservoir states of a raw input sequence (one native call on CPU).

        Parameters
        ----------
        u : TensorLike
            ``(T, R)``, ``(T, B, R)`` or, stacked, ``(T, K, B, R)`` raw inputs (B sequences at once; ``(T, R)``/``(T, B, R)`` go to all networks).
        reset : bool
            Start from ``reset_state`` (the config's ``state_init``) instead of the current
            state (the default continues: a test sequence run after the training one).

        Returns
        -------
        torch.Tensor
            ``(T, M)``, ``(T, B, M)`` or, stacked, ``(T, K, M)`` / ``(T, K, B, M)``: the
            reservoir activities ``y(k+1)`` after each input ``u(k)``; what
            ``torchrc.readouts`` fit on. The outputs of the steps are in ``last_step``.
        """
        u = self._signal(u, "u", self.n_inputs, 4)
        if u.ndim < 2:
            raise ValueError(f"u must have a time dimension (T, ..., {self.n_inputs}), "
                             f"got {tuple(u.shape)}")
        unbatched = u.ndim == 2
        if unbatched:
            u = u.unsqueeze(1)
        batch = signals.batch_of(u, "u", u.ndim - 1, self.stacked, self.n_networks)
        if reset:
            self.reset_state(batch)
        self._ensure_state(batch)
        plan = self.general_plan() if u.ndim == 3 else None
        if plan is not None:
            _, states = self.native_run(u, record_states=True, record_outputs=False)
        else:
            states = []
            for u_t in self.encode(u):
                self.advance(u_t)
                states.append(self.state.y_res)
            states = torch.stack(states)
        return signals.public_shape(states, unbatched, self.stacked)

    @torch.no_grad()
    def generate(self, n: int, *, warmup: TensorLike | None = None) -> torch.Tensor:
        """Free-running (closed-loop) generation: each output becomes the next input.

        Needs ``n_inputs == n_outputs`` and a trained readout (``set_readout`` or an online
        rule). ``warmup`` (T_w, R): raw inputs driven first (teacher forcing; the state continues
        from the current one, zeros if none); the output of the last warm-up step (the
        prediction of the sample after the warm-up) is the first generated value and the input
        of the first closed-loop step, so ``n - 1`` closed-loop steps follow. Without it the
        generation continues from the current state and output: ``n`` closed-loop steps.

        Parameters
        ----------
        n : int
            Number of generated outputs.
        warmup : TensorLike or None
            ``(T_w, R)`` raw inputs driven first (teacher forcing), or None.

        Returns
        -------
        torch.Tensor
            ``(n, O)``, the ``n`` generated outputs (single network, batch 1); with ``warmup``,
            ``y[0]`` predicts the sample after ``warmup[-1]``.
        """
        if self.n_inputs != self.n_outputs:
            raise ValueError(f"generate feeds outputs back as inputs: needs n_inputs == "
                             f"n_outputs, got {self.n_inputs} and {self.n_outputs}")
        if self.stacked:
            raise ValueError("generate runs one network: use select(k) on a stacked Reservoir")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"n must be a positive int, got {n!r}")
        R = self.n_inputs
        if warmup is not None:
            w = self._signal(warmup, "warmup", R, 2)
            if w.ndim != 2 or w.shape[0] < 1:
                raise ValueError(f"warmup must be (T_w, {R}) with T_w >= 1, got {tuple(w.shape)}")
            self._ensure_state(1)
            u = torch.cat([w, w.new_zeros(n - 1, R)]).unsqueeze(1)
            start = w.shape[0]
        else:
            if self.batch_size is None:
                raise RuntimeError("generate without warmup continues a state: run inputs first")
            self._ensure_state(1)
            u = self.state.x_out[0].new_zeros(n, 1, R)
            u[0] = self.state.x_out[0]
            start = 0
        plan = self.general_plan()
        if plan is not None:
            outs, _ = self.native_run(u, closed_from=start)
        else:
            outs, prev = [], None
            for t in range(u.shape[0]):
                u_t = u[t] if t < max(start, 1) else prev
                prev = self.advance(u_t, encode=True)[0]
                outs.append(prev)
            outs = torch.stack(outs).unsqueeze(1)  # (T, K=1, B=1, O)
        y = outs[start - 1 if warmup is not None else 0:, 0, 0]
        if not torch.isfinite(y).all():
            raise FloatingPointError("generate: the closed loop diverged (non-finite outputs)")
        return y.contiguous()

    @torch.no_grad()
    def set_readout(self, readout: Readout) -> None:
        """Install a fitted readout (``torchrc.readouts``) as the network's output rows.

        ``readout.weight`` (O, M) (reservoir states) or, with ``readout_inputs=True``, (O, R + M)
        (the encoded input first, then the states: what ``features`` builds) goes to the
        connections into the outputs, its bias to ``out_bias``; afterwards ``step``,
        ``forward`` and ``generate`` produce the readout's outputs (the state needs the
        general form's readout of the new state).

        Parameters
        ----------
        readout : Readout
            A fitted readout, ``weight`` ``(O, M)`` or ``(O, R + M)``.
        """
        W = torch.as_tensor(readout.weight)
        O, M, R = self.n_outputs, self.n_reservoir, self.n_inputs
        with_u = self.config.readout_inputs
        shapes = [(O, M)] + ([(O, R + M)] if with_u else [])
        if tuple(W.shape) not in shapes:
            raise ValueError(f"readout weight must be {' or '.join(map(str, shapes))} (outputs x "
                             f"{'[inputs,] ' if with_u else ''}reservoir states), got "
                             f"{tuple(W.shape)}")
        if self.config.readout != "after":
            raise ValueError("set_readout needs readout='after' (the outputs read the new state)")
        cols = slice(R + O, R + O + M)
        if not bool(self.mask[:, :O, cols].all()):
            raise ValueError("set_readout needs every reservoir -> output connection present")
        b = getattr(readout, "bias", None)
        if b is not None and self.out_bias is None:
            raise ValueError("the readout has a bias but the Reservoir has readout_bias=False")
        version = tensor_version(self.weight)
        self.weight[:, :O, cols] = W[:, -M:].to(self.weight)
        self.weight[:, :O, :R + O] = 0.0
        if W.shape[1] == R + M:
            self.weight[:, :O, :R] = W[:, :R].to(self.weight)
        self.outputs_updated(version)
        if self.out_bias is not None:
            self.out_bias.copy_(torch.zeros(O) if b is None else torch.as_tensor(b))

    def features(self, u: TensorLike, states: torch.Tensor) -> torch.Tensor:
        """What the outputs read: ``[u_enc, states]`` with ``readout_inputs=True``, else ``states``.

        Parameters
        ----------
        u : TensorLike
            ``(T, ..., R)`` raw inputs.
        states : torch.Tensor
            ``(T, ..., M)`` from ``run``.

        Returns
        -------
        torch.Tensor
            ``(T, ..., F)``, ``F = R + M`` or ``M``.
        """
        if not self.config.readout_inputs:
            return states
        u = self._signal(u, "u", self.n_inputs, states.ndim)
        u = self.encode(u).to(states.dtype)
        return torch.cat([u.expand(*states.shape[:-1], u.shape[-1]), states], dim=-1)

    # ------------------------------------------------------------------ fixed-start runs
    def _predict_start(self) -> torch.Tensor:
        """The fixed random start (K, 1, N) of ``predict_sequence``: the draw of fresh
        generators seeded with ``predict_seed`` (made once, then replayed: the same numbers)."""
        key = (self.predict_seed, self.state_range, self.n_networks, self.n_neurons, self.dtype,
               self.device)
        start = getattr(self, "_start_cache", None)
        if start is None or start[0] != key:
            gens = [torch.Generator().manual_seed(self.predict_seed)
                    for _ in range(self.n_networks)]  # fmt: skip
            x = torch.stack([(torch.rand(1, self.n_neurons, generator=g, dtype=torch.float64)
                              * 2 - 1) * self.state_range for g in gens])
            start = (key, x.to(dtype=self.dtype, device=self.device))
            self._start_cache = start
        return start[1]

    @torch.no_grad()
    def predict_sequence(self, u: TensorLike) -> torch.Tensor:
        """Deterministic closed-loop run of a raw input sequence ``u`` (T, R) -> (T, O).

        The protocol of ``torchrc.models.run_recurrent``: reset to the fixed random state of
        ``predict_seed``, settle ``settle_steps`` steps on ``u[0]``, then one step per sample (the
        settling and the sequence each in one kernel call on CPU). The running state is saved and
        restored, so this never disturbs training.

        Parameters
        ----------
        u : TensorLike
            ``(T, R)`` raw inputs.

        Returns
        -------
        torch.Tensor
            ``(T, O)``; stacked ``(K, T, O)``, row k is network k.

        Raises
        ------
        FloatingPointError
            The output is non-finite (never returns NaN silently).
        """
        u = self._signal(u, "u", self.n_inputs, 2)
        if u.ndim != 2:
            raise ValueError(f"u must be (T, {self.n_inputs}), got {tuple(u.shape)}")
        saved = self.save_state()
        try:
            u_enc = self.encode(u).unsqueeze(1)  # (T, 1, R)
            self.reset_state(1, x0=self._predict_start())
            S = self.settle_steps
            if S:   # settling and sequence in one run (one kernel call; the same steps)
                u_enc = torch.cat([u_enc[:1].expand(S, 1, u_enc.shape[-1]), u_enc])
            out = self.run_encoded(u_enc)[S:]  # (T, K, 1, O)
        finally:
            self.restore_state(saved)
        if not torch.isfinite(out).all():
            raise FloatingPointError(
                "predict_sequence: the network output is non-finite (non-finite or diverging "
                "weights?)"
            )
        out = out[:, :, 0]
        return out.transpose(0, 1).contiguous() if self.stacked else out[:, 0].contiguous()

    def settle_query(self, u: np.ndarray, steps: int | None = None) -> np.ndarray | None:
        """``predict_sequence`` of ONE raw sample in one native call, on numpy arrays.

        From the fixed start of ``predict_seed``: ``steps`` settling steps on ``u``, then the
        query step (``predict_sequence(u[None])[0]`` for ``steps = settle_steps``; the
        outputs' sums are added in another order, equal to rounding). The running state is
        neither read nor written. For a caller that asks one query at a time (the guess of
        ``torchrc.HybridIK``); ``predict_sequence`` is the general, validated route.

        Parameters
        ----------
        u : numpy.ndarray
            ``(R,)`` raw input (cast to the module's dtype).
        steps : int, optional
            Settling steps before the query step (default ``settle_steps``).

        Returns
        -------
        numpy.ndarray or None
            ``(O,)`` or, stacked, ``(K, O)`` in the module's dtype; None where the network has
            no native route (then use ``predict_sequence``).

        Raises
        ------
        ValueError
            ``u`` is not ``(R,)``, holds NaN or inf, or ``steps`` is negative.
        FloatingPointError
            The output is not finite.
        """
        plan = self.fused_plan()
        if plan is None:
            return None
        u = np.ascontiguousarray(u, dtype=plan.w.dtype)
        if u.shape != (plan.R,):
            raise ValueError(f"u must be ({plan.R},), got {u.shape}")
        if steps is None:
            steps = self.settle_steps
        elif isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise ValueError(f"steps must be an int >= 0, got {steps!r}")
        # the start of _predict_start as a (K, N) array, kept by the plan (a new plan comes
        # with new tensors, dtype or device) with the draw's seed and range
        seed, r = self.predict_seed, self.state_range
        cached = plan.start_cache
        if cached is None or cached[0] != seed or cached[1] != r:
            start = self._predict_start()
            cached = plan.start_cache = (seed, r, np.ascontiguousarray(
                start.reshape(plan.K, -1).numpy()))
        out = np.empty((plan.K, plan.O), dtype=plan.w.dtype)
        code = plan.settle(u, cached[2], int(steps), out)
        if code == 1:
            raise ValueError("u contains NaN or inf")
        if code:
            raise FloatingPointError("settle_query: the network output is non-finite "
                                     "(non-finite or diverging weights?)")
        return out if self.stacked else out[0]

    @torch.no_grad()
    def predict(self, targets: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """The IK model protocol of ``torchrc.models``: joint angles for a target sequence.

        Parameters
        ----------
        targets : TensorLike
            ``(T, 2, 3)`` [left, right] tool-tip targets ``e`` (m).
        offsets : TensorLike
            ``(T, 2, 3)`` or ``(2, 3)`` tool offsets ``o`` (m), a ``(2, 3)`` broadcast over T.

        Returns
        -------
        torch.Tensor
            ``q_hat`` ``(T, O)`` (stacked: ``(K, T, O)``), in the module's dtype.

        Notes
        -----
        The input ``u = [o_left, o_right, e_left, e_right]`` is built by
        ``torchrc.data.inputs.as_inputs``; the run is ``predict_sequence``.
        """
        u = as_inputs(targets, offsets, dtype=self.dtype, device=self.device)
        if u.shape[-1] != self.n_inputs:
            raise ValueError(
                f"predict builds {u.shape[-1]} inputs but the network has n_inputs={self.n_inputs}"
            )
        return self.predict_sequence(u)
