"""Why a trained reservoir does (not) generalize: closed-loop stability and settling.

The network with its output feedback is the autonomous map (eqs. 2–4) for a fixed input u::

    x(k+1) = F(x(k)) = W_net · y(x(k)) + W_in · u,   y = [x_O (linear outputs), f(x_res)]

Its Jacobian at a state x is ``A = W_net · diag(f'(x))`` with f' = 1 for the outputs and
``a·y(1−y)`` for the Fermi neurons. ``loop_spectral_radius`` returns ρ(A) at the state reached
after settling on u: ρ < 1 means the attractor the network settles into is locally stable (a small
disturbance dies out); ρ ≥ 1 means the settled output can drift or oscillate — the open-loop
"feedforward" answer is then not a fixed function of the input. ``settling`` measures how far the
outputs still move after k settle steps.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from torchrc.data.inputs import as_inputs

if TYPE_CHECKING:
    from torchrc.reservoir import Reservoir
    from torchrc.types import TensorLike

__all__ = ["loop_jacobian", "loop_spectral_radius", "settling"]


@torch.no_grad()
def _settle(reservoir, u: torch.Tensor, steps: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    reservoir.reset_state(batch=1, generator=g)
    outs = []
    for _ in range(steps):
        outs.append(reservoir.step(u.reshape(1, -1)).reshape(-1).clone())
    return torch.stack(outs) if outs else None


@torch.no_grad()
def loop_jacobian(reservoir: Reservoir) -> torch.Tensor:
    """The loop Jacobian ``A = W_net · diag(f'(x))`` at the reservoir's current state.

    Parameters
    ----------
    reservoir : Reservoir
        A single network (``reservoir.select(k)`` picks one).

    Returns
    -------
    Tensor, shape (N, N)
        ``A``.

    Raises
    ------
    ValueError
        More than one network.
    """
    if reservoir.n_networks != 1:
        raise ValueError("loop_jacobian takes a single network; use reservoir.select(k)")
    y_res = reservoir.y[..., reservoir.n_outputs:].reshape(-1)
    a = reservoir.gain.reshape(-1)
    fprime = torch.cat([torch.ones(reservoir.n_outputs, dtype=y_res.dtype), a * y_res * (1 - y_res)])
    return reservoir.W_net.reshape(reservoir.n_neurons, reservoir.n_neurons) * fprime


@torch.no_grad()
def loop_spectral_radius(reservoir: Reservoir, targets: TensorLike, offsets: TensorLike,
                         settle_steps: int | None = None) -> torch.Tensor:
    """The spectral radius ρ(A) of the ``loop_jacobian`` after settling on each sample.

    Parameters
    ----------
    reservoir : Reservoir
        A single network.
    targets : TensorLike, shape (T, 2, 3)
        Targets (m).
    offsets : TensorLike, shape (2, 3) or (T, 2, 3)
        Tool offsets (m).
    settle_steps : int, optional
        Steps on each sample's fixed input (default ``reservoir.settle_steps``; at least 1).

    Returns
    -------
    Tensor, shape (T,)
        ρ(A) per sample (float64).
    """
    u = as_inputs(targets, offsets, dtype=reservoir.dtype)
    steps = reservoir.settle_steps if settle_steps is None else settle_steps
    rho = []
    for u_t in u:
        _settle(reservoir, u_t, max(steps, 1))
        rho.append(torch.linalg.eigvals(loop_jacobian(reservoir).double()).abs().max())
    return torch.stack(rho)


@torch.no_grad()
def settling(reservoir: Reservoir, targets: TensorLike, offsets: TensorLike,
             steps: int = 200) -> torch.Tensor:
    """Output movement ‖q̂(k) − q̂(k−1)‖ during ``steps`` steps on each sample's fixed input.

    Parameters
    ----------
    reservoir : Reservoir
        A single network.
    targets : TensorLike, shape (T, 2, 3)
        Targets (m).
    offsets : TensorLike, shape (2, 3) or (T, 2, 3)
        Tool offsets (m).
    steps : int, default 200
        Steps per sample.

    Returns
    -------
    Tensor, shape (T, steps - 1)
        The movement (rad); a stable attractor shows a geometric decay to ~0.
    """
    u = as_inputs(targets, offsets, dtype=reservoir.dtype)
    moves = []
    for u_t in u:
        q = _settle(reservoir, u_t, steps)
        moves.append(torch.linalg.vector_norm(q[1:] - q[:-1], dim=-1))
    return torch.stack(moves)
