"""Fused training epochs: every cycle of steps + BPDC + IP in one call of the compiled kernel.

When the reservoir has a compiled kernel (``Reservoir.fused_plan``, CPU, float32/64), the
learners are plain ``BPDC`` / ``IntrinsicPlasticity`` of
this reservoir without step hooks and the schedulers are ``ExponentialLR`` on them,
``torchrc.reservoir.online.run_epoch`` runs every cycle as one kernel call (``T`` steps, each
followed by BPDC then IP) instead of ``T`` x ~20 PyTorch ops. The learning rate of each step is
the one the schedulers would have produced (``lr_{n+1} = lr_n * gamma``, the same float products),
and afterwards the optimizers' step counts, ``param_groups`` lrs and the schedulers'
``last_epoch`` are where the per-step loop leaves them. The results equal the per-step loop to
float rounding (``tests/test_batched.py``). Anything else (other schedulers, hooks, GPU) takes the
per-step loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Real
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch.optim.lr_scheduler import ExponentialLR

from torchrc.compat.torch import fast_forward_scheduler, has_step_hooks
from torchrc.optim import BPDC, IntrinsicPlasticity
from torchrc.reservoir.state import StepTrace

if TYPE_CHECKING:
    from torchrc.reservoir.native import Plan
    from torchrc.reservoir.network import Reservoir

__all__ = ["fused_epoch", "fused_setup"]


def fused_setup(reservoir: Reservoir, bpdc: BPDC | None, ip: IntrinsicPlasticity | None,
                schedulers: Sequence[ExponentialLR], learn_cycles: int
                ) -> tuple[Plan, dict[int, ExponentialLR]] | None:  # fmt: skip
    """Whether the epoch can run in the fused kernel (see the module docstring).

    Parameters
    ----------
    reservoir : Reservoir
        The network.
    bpdc : BPDC or None
        Its BPDC optimizer.
    ip : IntrinsicPlasticity or None
        Its IP optimizer.
    schedulers : Sequence[ExponentialLR]
        The learning-rate schedulers of the optimizers.
    learn_cycles : int
        Cycles with learning in the epoch.

    Returns
    -------
    tuple[Plan, dict[int, ExponentialLR]] or None
        ``(plan, {id(optimizer): scheduler})``, or None: run the per-step loop.
    """
    if learn_cycles < 1 or (bpdc is None and ip is None):
        return None
    plan = reservoir.fused_plan()
    if plan is None or (ip is not None and getattr(ip, "target", "exponential") != "exponential"):
        return None
    for opt, cls, params in (
        (bpdc, BPDC, [reservoir.weight]),
        (ip, IntrinsicPlasticity, [reservoir.gain, reservoir.bias]),
    ):
        if opt is None:
            continue
        if type(opt) is not cls or has_step_hooks(opt) or len(opt.param_groups) != 1:
            return None
        group = opt.param_groups[0]
        mine = len(group["params"]) == len(params)
        if not mine or any(a is not b for a, b in zip(group["params"], params)):
            return None
        if not isinstance(group["lr"], Real):
            return None
    scheds = {}
    for s in schedulers:
        opt = getattr(s, "optimizer", None)
        if type(s) is not ExponentialLR or (opt is not bpdc and opt is not ip) or id(opt) in scheds:
            return None
        scheds[id(opt)] = s
    return plan, scheds


def _lr_sequence(opt, scheds: dict, T: int):
    """The lr of each of the next T learning steps (float64 (T,)) and a function that moves the
    optimizer's lr and its scheduler to where T ``scheduler.step()`` calls would leave them."""
    group = opt.param_groups[0]
    s = scheds.get(id(opt))
    if s is None:
        return torch.full((T,), float(group["lr"]), dtype=torch.float64), lambda: None
    # ExponentialLR: lr <- lr * gamma after every step; cumprod is the same sequential products
    seq = np.cumprod(np.concatenate(([group["lr"]], np.full(T, s.gamma))))

    def advance():
        group["lr"] = float(seq[T])
        fast_forward_scheduler(s, T)

    return torch.from_numpy(seq[:T].copy()), advance


def fused_epoch(reservoir: Reservoir, u: torch.Tensor, d: torch.Tensor, bpdc: BPDC | None,
                ip: IntrinsicPlasticity | None, fused: tuple[Plan, dict[int, ExponentialLR]],
                learn_cycles: int, washout_cycles: int,
                generator: torch.Generator | Sequence[torch.Generator] | None
                ) -> torch.Tensor:  # fmt: skip
    """``torchrc.reservoir.online.run_epoch`` with every cycle in one kernel call.

    Parameters
    ----------
    reservoir : Reservoir
        The network, trained in place.
    u : torch.Tensor
        ``(T, R)`` raw inputs (checked).
    d : torch.Tensor
        ``(T, O)`` targets (checked).
    bpdc : BPDC or None
        The BPDC optimizer.
    ip : IntrinsicPlasticity or None
        The IP optimizer.
    fused : tuple[Plan, dict[int, ExponentialLR]]
        What ``fused_setup`` returned.
    learn_cycles : int
        Cycles with learning.
    washout_cycles : int
        Cycles without learning, first.
    generator : torch.Generator or Sequence[torch.Generator] or None
        For the random reset.

    Returns
    -------
    torch.Tensor
        ``(C, K)`` RMS output error per cycle.

    Raises
    ------
    FloatingPointError
        A cycle left the adapted weights or the output error non-finite (naming the cycle and
        its steps); the network then holds the non-finite values.
    """
    plan, scheds = fused
    K, O, M = reservoir.n_networks, reservoir.n_outputs, reservoir.n_reservoir
    T = u.shape[0]
    u_enc, d = reservoir.encode(u).contiguous(), d.contiguous()
    reservoir.reset_state(1, generator=generator)
    st = reservoir.state
    x_out = st.x_out.reshape(K, O).clone()
    x_res, y_res = st.x_res.reshape(K, M).clone(), st.y_res.reshape(K, M).clone()
    e_prev = torch.zeros(K, O, dtype=x_out.dtype)
    has_prev = torch.zeros(K, dtype=torch.int32)
    hyper = torch.zeros(K, 6, dtype=torch.float64)  # [s_bpdc, s_ip, eps, h, c, 1/mu]
    hyper[:, :2] = 1.0
    bounds = (1.0, 1.0, 1.0)
    f64 = torch.float64  # Python floats as they are: the per-step loop uses them in double
    if bpdc is not None:
        scale, eps = bpdc.per_network()
        hyper[:, 0], hyper[:, 2] = torch.tensor(scale, dtype=f64), torch.tensor(eps, dtype=f64)
    if ip is not None:
        scale, mu = ip.per_network()
        hyper[:, 1] = torch.tensor(scale, dtype=f64)
        hyper[:, 3:6] = torch.tensor([IntrinsicPlasticity.constants(m) for m in mu], dtype=f64)
        g = ip.param_groups[0]
        bounds = (g["a_min"], g["a_max"], g["b_max"])
    threads = torch.get_num_threads()
    rms = []
    for c in range(washout_cycles + learn_cycles):
        lr_b = lr_i = None
        moves = []
        if c >= washout_cycles:
            if bpdc is not None:
                lr_b, move = _lr_sequence(bpdc, scheds, T)
                moves.append(move)
            if ip is not None:
                lr_i, move = _lr_sequence(ip, scheds, T)
                moves.append(move)
        sq, z_last = plan.cycle(
            u_enc, d, x_out, x_res, y_res, e_prev, has_prev, lr_b, lr_i, hyper, bounds,
            reservoir.has_output_feedback, threads,
        )  # fmt: skip
        for move in moves:
            move()
        where = f"in cycle {c} of the fused epoch (steps {st.index + c * T + 1}..{st.index + (c + 1) * T})"
        for opt in (bpdc, ip):
            if opt is not None:
                opt.check_finite(where)
        if not torch.isfinite(sq).all():
            raise FloatingPointError(f"the output error became non-finite {where}")
        rms.append((sq / (T * O)).sqrt())
    n_learn = learn_cycles * T
    # leave the module, optimizers and schedulers as the per-step loop would
    st.x_out, st.x_res, st.y_res = x_out.view(K, 1, O), x_res.view(K, 1, M), y_res.view(K, 1, M)
    st.err = e_prev.view(K, 1, O)
    st.index += (washout_cycles + learn_cycles) * T
    st.trace = StepTrace(z_last.view(K, 1, -1), st.x_out, st.x_res, st.y_res, st.err, None,
                         st.index)  # fmt: skip
    for opt in (bpdc, ip):
        if opt is not None:
            opt.count_applied(st.trace, n_learn)  # already applied: step() on it is an error
    return torch.stack(rms).to(reservoir.dtype)
