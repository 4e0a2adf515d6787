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

import torch

from torchrc.data.inputs import as_inputs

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
def loop_jacobian(reservoir) -> torch.Tensor:
    """``A = W_net · diag(f'(x))`` (N, N) at the reservoir's current state (single network)."""
    if reservoir.n_networks != 1:
        raise ValueError("loop_jacobian takes a single network; use reservoir.select(k)")
    y_res = reservoir.y[..., reservoir.n_outputs:].reshape(-1)
    a = reservoir.gain.reshape(-1)
    fprime = torch.cat([torch.ones(reservoir.n_outputs, dtype=y_res.dtype), a * y_res * (1 - y_res)])
    return reservoir.W_net.reshape(reservoir.n_neurons, reservoir.n_neurons) * fprime


@torch.no_grad()
def loop_spectral_radius(reservoir, targets, offsets, settle_steps: int | None = None) -> torch.Tensor:
    """ρ(A) after settling on each sample: targets (T, 2, 3), offsets (2, 3) or (T, 2, 3) -> (T,)."""
    u = as_inputs(targets, offsets, dtype=reservoir.dtype)
    steps = reservoir.settle_steps if settle_steps is None else settle_steps
    rho = []
    for u_t in u:
        _settle(reservoir, u_t, max(steps, 1))
        rho.append(torch.linalg.eigvals(loop_jacobian(reservoir).double()).abs().max())
    return torch.stack(rho)


@torch.no_grad()
def settling(reservoir, targets, offsets, steps: int = 200) -> torch.Tensor:
    """Output movement ‖q̂(k) − q̂(k−1)‖ during ``steps`` steps on each sample's fixed input.

    -> (T, steps - 1) in radians; a stable attractor shows a geometric decay to ~0.
    """
    u = as_inputs(targets, offsets, dtype=reservoir.dtype)
    moves = []
    for u_t in u:
        q = _settle(reservoir, u_t, steps)
        moves.append(torch.linalg.vector_norm(q[1:] - q[:-1], dim=-1))
    return torch.stack(moves)
