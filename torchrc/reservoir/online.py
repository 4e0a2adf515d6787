"""The paper's online training schedule (section IV.A, Table I), without Lightning.

One *cycle* is one presentation of the whole training sequence ``u(t), d(t), t = 1..T``. One
*epoch*: re-initialise the state randomly, one cycle without learning (washout), then five cycles
with learning -- after every sample BPDC adapts the connections into the outputs towards ``d(t)``
and IP adapts the reservoir neurons' gain and bias. Both learning rates decay exponentially from
their start to their end value over all learning steps of the whole training (Table I):
``lr(n) = start * (end / start) ** (n / (S - 1))`` for learning step ``n = 0 .. S-1``, implemented
with ``torch.optim.lr_scheduler.ExponentialLR`` stepped after every learning step.

``train_online`` runs the whole thing; ``make_learners`` + ``run_epoch`` let a caller
(e.g. a LightningModule) run one epoch at a time while keeping optimizers and schedulers itself.

Fused epochs: with the compiled kernel, plain BPDC/IP learners and ``ExponentialLR`` schedules,
``run_epoch`` runs each cycle in one kernel call (``torchrc.reservoir.fused``); results equal
the per-step loop to float rounding. Anything else takes the per-step loop.

Several networks (``Reservoir(seeds=[...])``) train in the same calls, independently: per-network
``lr_scale``, ``eps`` and ``mu`` (see ``make_learners``) make it a hyper-parameter grid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch.optim.lr_scheduler import ExponentialLR

from torchrc.compat.torch import has_step_hooks
from torchrc.optim import BPDC, IntrinsicPlasticity
from torchrc.optim.schedule import decay_gamma
from torchrc.reservoir.fused import fused_epoch, fused_setup
from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.signals import as_signal

if TYPE_CHECKING:
    from torchrc.types import TensorLike

__all__ = [
    "TrainingCurve",
    "decay_gamma",
    "make_learners",
    "run_epoch",
    "steps_per_epoch",
    "train_online",
]

#: Table I learning-rate schedules (start, end).
BPDC_LR = (0.25, 0.001)
IP_LR = (0.025, 0.0001)


@dataclass
class TrainingCurve:
    """Training curve returned by ``train_online``.

    Attributes
    ----------
    rms : torch.Tensor
        ``(E,)`` or, stacked, ``(E, K)``: RMS joint error (radians, over samples and the O
        outputs) of each epoch's learning cycles, measured online: the output of each step
        before that step's BPDC update.
    rms_cycles : torch.Tensor
        ``(E, C)`` or, stacked, ``(E, C, K)``: per-cycle RMS error,
        ``C = washout_cycles + learn_cycles`` (washout cycles first).
    """

    rms: torch.Tensor
    rms_cycles: torch.Tensor


def steps_per_epoch(T: int, learn_cycles: int = 5) -> int:
    """Number of learning steps (BPDC/IP updates, scheduler steps) in one epoch.

    Parameters
    ----------
    T : int
        Samples of the training sequence.
    learn_cycles : int
        Cycles with learning per epoch.

    Returns
    -------
    int
        ``T * learn_cycles``.
    """
    return T * learn_cycles


def make_learners(
    reservoir: Reservoir,
    total_steps: int,
    *,
    bpdc_lr: tuple[float, float] | None = BPDC_LR,
    ip_lr: tuple[float, float] | None = IP_LR,
    eps: float | Sequence[float] = 0.002,
    mu: float | Sequence[float] = 0.1,
    bpdc_scale: Sequence[float] | None = None,
    ip_scale: Sequence[float] | None = None,
) -> tuple[BPDC | None, IntrinsicPlasticity | None, list[ExponentialLR]]:
    """Build the optimizers and their exponential lr schedules for ``total_steps`` learning steps.

    Parameters
    ----------
    reservoir : Reservoir
        The network the rules train.
    total_steps : int
        Learning steps of the whole training, e.g. ``epochs * steps_per_epoch(T)``.
    bpdc_lr : tuple[float, float] or None
        BPDC's ``(start, end)`` learning rate (Table I default); None disables BPDC.
    ip_lr : tuple[float, float] or None
        IP's ``(start, end)`` learning rate (Table I default); None disables IP (e.g. BPDC
        alone).
    eps : float or Sequence[float]
        BPDC epsilon (Table I), one for all networks or one per network.
    mu : float or Sequence[float]
        IP target mean (Table I), one for all networks or one per network.
    bpdc_scale : Sequence[float] or None
        Per-network multipliers of the whole BPDC schedule (network k learns with
        ``scale_k * lr(n)``), e.g. a grid of start rates with the same decay.
    ip_scale : Sequence[float] or None
        Per-network multipliers of the whole IP schedule.

    Returns
    -------
    bpdc : BPDC or None
        The BPDC optimizer.
    ip : IntrinsicPlasticity or None
        The IP optimizer.
    schedulers : list of ExponentialLR
        Step them once after every learning step (``run_epoch`` does).
    """
    bpdc = ip = None
    schedulers = []
    if bpdc_lr is not None:
        bpdc = BPDC(reservoir, lr=bpdc_lr[0], eps=eps, lr_scale=bpdc_scale)
        schedulers.append(ExponentialLR(bpdc, decay_gamma(*bpdc_lr, total_steps)))
    if ip_lr is not None:
        ip = IntrinsicPlasticity(reservoir, lr=ip_lr[0], mu=mu, lr_scale=ip_scale)
        schedulers.append(ExponentialLR(ip, decay_gamma(*ip_lr, total_steps)))
    return bpdc, ip, schedulers


def _sequences(reservoir: Reservoir, u, d):
    u = as_signal(u, "u", reservoir.n_inputs, 2, reservoir.weight)
    d = as_signal(d, "d", reservoir.n_outputs, 2, reservoir.weight)
    if u.ndim != 2 or d.ndim != 2:
        raise ValueError(
            f"u and d must be (T, R) and (T, O), got {tuple(u.shape)} and {tuple(d.shape)}"
        )
    if u.shape[0] != d.shape[0] or u.shape[0] == 0:
        raise ValueError(
            f"u and d need the same number T >= 1 of samples, got {u.shape[0]} and {d.shape[0]}"
        )
    return u, d


@torch.no_grad()
def run_epoch(
    reservoir: Reservoir,
    u: TensorLike,
    d: TensorLike,
    bpdc: BPDC | None = None,
    ip: IntrinsicPlasticity | None = None,
    schedulers: Sequence[ExponentialLR] = (),
    *,
    learn_cycles: int = 5,
    washout_cycles: int = 1,
    generator: torch.Generator | Sequence[torch.Generator] | None = None,
) -> torch.Tensor:
    """One epoch (section IV.A): random reset, cycles without, then with learning.

    Parameters
    ----------
    reservoir : Reservoir
        The network, trained in place.
    u : TensorLike
        ``(T, R)`` raw training inputs (encoded by the reservoir); shared by all stacked
        networks.
    d : TensorLike
        ``(T, O)`` target outputs (joint angles); ``d(t)`` is the target of the step that
        consumes ``u(t)``.
    bpdc : BPDC or None
        Applied after every sample of the learning cycles (first).
    ip : IntrinsicPlasticity or None
        Applied after every sample of the learning cycles (after BPDC).
    schedulers : Sequence[ExponentialLR]
        Learning-rate schedulers, stepped after every learning step (state kept by the caller).
        The optimizers' first update of the epoch goes through ``opt.step()``; later ones call
        their public ``update()`` directly when no step hooks are registered, skipping
        ``Optimizer.step``'s profiling wrapper (a large share of a step's cost).
    learn_cycles : int
        Cycles with learning.
    washout_cycles : int
        Cycles without learning, first.
    generator : torch.Generator or Sequence[torch.Generator] or None
        For the random reset (default: the reservoir's own generators).

    Returns
    -------
    torch.Tensor
        ``(C,)`` or, stacked, ``(C, K)``: RMS output error per cycle,
        ``C = washout_cycles + learn_cycles``.

    Raises
    ------
    ValueError
        ``u`` or ``d`` of the wrong shape, with NaN/inf, or of different lengths.
    """
    u, d = _sequences(reservoir, u, d)
    fused = fused_setup(reservoir, bpdc, ip, schedulers, learn_cycles)
    if fused is not None:
        out = fused_epoch(reservoir, u, d, bpdc, ip, fused, learn_cycles, washout_cycles, generator)
        return out if reservoir.stacked else out[:, 0]
    u_steps = list(reservoir.encode(u).unsqueeze(1).unbind(0))  # T x (1, R)
    d_steps = list(d.unsqueeze(1).unbind(0))  # T x (1, O)
    d_cycle = d.unsqueeze(1).unsqueeze(1)  # (T, 1, 1, O)
    reservoir.reset_state(1, generator=generator)
    advance = reservoir.advance
    opts = [opt for opt in (bpdc, ip) if opt is not None]
    first = [opt.step for opt in opts]  # the public step once per epoch (lets schedulers see it)
    fast = [opt.step if has_step_hooks(opt) else opt.update for opt in opts]
    sched = [s.step for s in schedulers]

    rms = []
    for c in range(washout_cycles + learn_cycles):
        learn = c >= washout_cycles
        outs = []
        for u_t, d_t in zip(u_steps, d_steps):
            outs.append(advance(u_t, d_t))
            if learn:
                for f in first or fast:
                    f()
                first = None
                for f in sched:
                    f()
        err = torch.stack(outs) - d_cycle  # (T, K, 1, O)
        rms.append(err.square().mean(dim=(0, 2, 3)).sqrt())
    out = torch.stack(rms)  # (C, K)
    return out if reservoir.stacked else out[:, 0]


def train_online(
    reservoir: Reservoir,
    u: TensorLike,
    d: TensorLike,
    epochs: int,
    *,
    learn_cycles: int = 5,
    washout_cycles: int = 1,
    bpdc_lr: tuple[float, float] | None = BPDC_LR,
    ip_lr: tuple[float, float] | None = IP_LR,
    eps: float | Sequence[float] = 0.002,
    mu: float | Sequence[float] = 0.1,
    bpdc_scale: Sequence[float] | None = None,
    ip_scale: Sequence[float] | None = None,
    generator: torch.Generator | Sequence[torch.Generator] | None = None,
    callback: Callable[[int, torch.Tensor], None] | None = None,
) -> TrainingCurve:
    """Train a reservoir online with the paper's schedule (section IV.A, Table I).

    ``epochs`` times ``run_epoch``; the learning rates decay exponentially over all
    ``epochs * learn_cycles * T`` learning steps (``make_learners``): ``lr(n) = start *
    gamma^n`` with ``gamma = (end / start)^(1 / (total - 1))`` (``decay_gamma``).

    Parameters
    ----------
    reservoir : Reservoir
        Trained in place (single or stacked).
    u : TensorLike
        ``(T, R)`` training inputs (the paper: T = 1024, four offsets concatenated in time).
    d : TensorLike
        ``(T, O)`` target outputs.
    epochs : int
        Number of epochs (>= 1).
    learn_cycles : int
        Cycles per epoch with learning (paper: 5).
    washout_cycles : int
        Cycles per epoch without learning, first (paper: 1).
    bpdc_lr : tuple[float, float] or None
        BPDC's ``(start, end)`` learning rate; None disables BPDC.
    ip_lr : tuple[float, float] or None
        IP's ``(start, end)`` learning rate; None disables IP.
    eps : float or Sequence[float]
        BPDC epsilon (one per network for a grid).
    mu : float or Sequence[float]
        IP target mean (one per network for a grid).
    bpdc_scale : Sequence[float] or None
        Per-network multipliers of the BPDC schedule (``make_learners``).
    ip_scale : Sequence[float] or None
        Per-network multipliers of the IP schedule.
    generator : torch.Generator or Sequence[torch.Generator] or None
        Random resets (default: the reservoir's own generators).
    callback : Callable[[int, torch.Tensor], None] or None
        ``callback(epoch, rms_cycles)`` after every epoch, e.g. for logging.

    Returns
    -------
    TrainingCurve
        The per-epoch and per-cycle RMS errors.

    Raises
    ------
    ValueError
        ``epochs < 1``, or bad ``u``/``d`` (as ``run_epoch``).
    """
    if epochs < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs}")
    u, d = _sequences(reservoir, u, d)
    total = epochs * steps_per_epoch(u.shape[0], learn_cycles)
    bpdc, ip, schedulers = make_learners(
        reservoir, total, bpdc_lr=bpdc_lr, ip_lr=ip_lr, eps=eps, mu=mu,
        bpdc_scale=bpdc_scale, ip_scale=ip_scale,
    )  # fmt: skip
    curves = []
    for epoch in range(epochs):
        r = run_epoch(
            reservoir,
            u,
            d,
            bpdc,
            ip,
            schedulers,
            learn_cycles=learn_cycles,
            washout_cycles=washout_cycles,
            generator=generator,
        )
        if callback is not None:
            callback(epoch, r)
        curves.append(r)
    rms_cycles = torch.stack(curves)  # (E, C[, K])
    learn = rms_cycles[:, washout_cycles:]
    rms = (
        learn.square().mean(dim=1).sqrt()
        if learn_cycles > 0
        else torch.full_like(rms_cycles[:, 0], float("nan"))
    )
    return TrainingCurve(rms=rms, rms_cycles=rms_cycles)
